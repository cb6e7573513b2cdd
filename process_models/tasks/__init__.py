"""One transformer per basic task type, behind :class:`process_models.contract.TaskTransformer`."""

from __future__ import annotations

from process_models.contract import TaskTransformer
from process_models.planning import PlanningContext
from process_models.tasks.move import MoveTransformer
from process_models.tasks.pick import PickTransformer
from process_models.tasks.place import PlaceTransformer
from process_models.tasks.stop import StopTransformer
from process_models.tasks.wait import WaitTransformer

TRANSFORMER_TYPES: tuple[type[TaskTransformer], ...] = (
    MoveTransformer,
    PickTransformer,
    PlaceTransformer,
    WaitTransformer,
    StopTransformer,
)


def build_transformers(context: PlanningContext) -> dict[str, TaskTransformer]:
    """One transformer per task kind (``move``, ``pick``, ...), sharing ``context``."""
    return {t.task_type.kind: t(context) for t in TRANSFORMER_TYPES}


__all__ = [
    "MoveTransformer",
    "PickTransformer",
    "PlaceTransformer",
    "StopTransformer",
    "WaitTransformer",
    "TRANSFORMER_TYPES",
    "build_transformers",
]
