"""``move(target)``: one joint-space segment to the taught point of the target."""

from __future__ import annotations

import numpy as np

from process_models.collision import Scene
from process_models.contract import TaskTransformer
from sbc.kernel.contracts import MotionPlan
from sbc.kernel.tasks import Move, Task


class MoveTransformer(TaskTransformer):
    """Moves the TCP to ``home``, above ``tl:K`` or above ``station:P``.

    The plan is one time-optimal segment to the cached taught point, or no step when
    the robot is already there.
    """

    task_type = Move

    def transform(
        self, task: Task, start_rad: np.ndarray, scene: Scene | None = None
    ) -> MotionPlan:
        """See :meth:`TaskTransformer.transform`; ends at the target's taught point."""
        if not isinstance(task, Move):
            raise self.wrong_task(task)
        goal = self.context.taught.target(task.target)
        steps, _ = self.context.path(start_rad, goal, what=f"move({task.target})", scene=scene)
        return MotionPlan.of(task, steps)
