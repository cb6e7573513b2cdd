"""``wait(cycles)``: the learned action None; the robot does not move."""

from __future__ import annotations

import numpy as np

from process_models.collision import Scene
from process_models.contract import TaskTransformer
from sbc.kernel.contracts import MotionPlan
from sbc.kernel.errors import PlanningError
from sbc.kernel.tasks import Task, Wait


class WaitTransformer(TaskTransformer):
    """Plans no motion.

    Decision: a wait plan has no steps at all (not a still segment of one cycle's
    length), because the belt cycle's duration is the runtime's business, not the
    robot's; the robot stays where it is and the interface's clock is advanced by the
    runtime when it advances the belt ``cycles`` times.
    """

    task_type = Wait

    def transform(
        self, task: Task, start_rad: np.ndarray, scene: Scene | None = None
    ) -> MotionPlan:
        """See :meth:`TaskTransformer.transform`; the plan has no steps.

        Raises:
            PlanningError: if ``cycles`` is not a positive integer.
        """
        if not isinstance(task, Wait):
            raise self.wrong_task(task)
        if type(task.cycles) is not int or task.cycles < 1:
            raise PlanningError(f"wait: cycles must be a positive integer, got {task.cycles!r}")
        return MotionPlan.of(task)
