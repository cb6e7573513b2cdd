"""The basic task vocabulary of control models (formula (2) of the paper).

A control model's task sequence is a list of these; the process model turns each task
into robot motion. Tasks are plain frozen dataclasses with a JSON form
``{"task": "<kind>", ...parameters}``.

Named poses ("taught points") used by ``move``: ``home``, ``tl:K`` (above transfer
location K) and ``station:P`` (above the mount pose of part P at the assembly station).
"""

from __future__ import annotations

import re
from dataclasses import asdict, dataclass
from typing import Any, ClassVar

from sbc.kernel.errors import ControlModelError

_TARGET = re.compile(r"^(home|tl:[1-9]\d*|station:[1-9]\d*)$")


@dataclass(frozen=True)
class Task:
    """Base class of every basic task."""

    kind: ClassVar[str] = ""

    def to_dict(self) -> dict[str, Any]:
        """JSON form: ``{"task": kind, **parameters}``."""
        return {"task": self.kind, **asdict(self)}


@dataclass(frozen=True)
class Move(Task):
    """Move the tool centre point above a named pose.

    Attributes:
        target: ``home``, ``tl:K`` or ``station:P``.
    """

    target: str
    kind: ClassVar[str] = "move"


@dataclass(frozen=True)
class Pick(Task):
    """Descend at transfer location ``tl``, grasp ``part``, retreat."""

    tl: int
    part: int
    kind: ClassVar[str] = "pick"


@dataclass(frozen=True)
class Place(Task):
    """Descend to the mount pose of ``part`` at the assembly station, release, retreat."""

    part: int
    kind: ClassVar[str] = "place"


@dataclass(frozen=True)
class Wait(Task):
    """Do nothing for ``cycles`` belt cycles (the learned action None)."""

    cycles: int = 1
    kind: ClassVar[str] = "wait"


@dataclass(frozen=True)
class Stop(Task):
    """The assembly is complete: return to home and end the run (the paper's cancel)."""

    kind: ClassVar[str] = "stop"


TASK_TYPES: dict[str, type[Task]] = {t.kind: t for t in (Move, Pick, Place, Wait, Stop)}


def pick_place_tasks(tl: int, part: int) -> tuple[Task, ...]:
    """Expand the learned action Pick&Place of ``part`` on TL ``tl`` into basic tasks."""
    return (Move(f"tl:{tl}"), Pick(tl, part), Move(f"station:{part}"), Place(part))


def action_tasks(action: int, tl_parts: tuple[int, ...] | list[int]) -> tuple[Task, ...]:
    """Basic tasks for a learned action in a state whose belt holds ``tl_parts``.

    Args:
        action: 0 = None (one ``wait``), k >= 1 = Pick&Place of the part on TL k.
        tl_parts: Part number on each TL (0 = empty).
    """
    if action == 0:
        return (Wait(1),)
    return pick_place_tasks(action, int(tl_parts[action - 1]))


def task_from_dict(data: Any, where: str = "task") -> Task:
    """Parse a task's JSON form, with a clear error for a bad one."""
    if not isinstance(data, dict) or not isinstance(data.get("task"), str):
        raise ControlModelError(f"{where}: expected an object with a 'task' name, got {data!r}")
    kind = data["task"]
    cls = TASK_TYPES.get(kind)
    if cls is None:
        raise ControlModelError(
            f"{where}: unknown task {kind!r}; expected one of {sorted(TASK_TYPES)}"
        )
    params = {k: v for k, v in data.items() if k != "task"}
    try:
        task = cls(**params)
    except TypeError:
        raise ControlModelError(f"{where}: bad parameters {params!r} for task {kind!r}") from None
    for name, value in params.items():
        if name == "target":
            if not isinstance(value, str) or not _TARGET.match(value):
                raise ControlModelError(
                    f"{where}.target: expected 'home', 'tl:K' or 'station:P', got {value!r}"
                )
        elif type(value) is not int or value < 1:
            raise ControlModelError(f"{where}.{name}: expected a positive integer, got {value!r}")
    return task
