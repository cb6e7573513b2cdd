"""``stop()``: the assembly is complete; return home."""

from __future__ import annotations

import numpy as np

from process_models.collision import Scene
from process_models.contract import TaskTransformer
from sbc.kernel.contracts import MotionPlan
from sbc.kernel.tasks import Stop, Task


class StopTransformer(TaskTransformer):
    """One segment to the home configuration (none if the robot is already there)."""

    task_type = Stop

    def transform(
        self, task: Task, start_rad: np.ndarray, scene: Scene | None = None
    ) -> MotionPlan:
        """See :meth:`TaskTransformer.transform`; ends at home."""
        if not isinstance(task, Stop):
            raise self.wrong_task(task)
        steps, _ = self.context.path(
            start_rad, self.context.taught.home_rad, what="stop", scene=scene
        )
        return MotionPlan.of(task, steps)
