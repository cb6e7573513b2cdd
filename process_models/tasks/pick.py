"""``pick(tl, part)``: descend at the TL, close the gripper on the part, retreat up."""

from __future__ import annotations

import numpy as np

from process_models.contract import TaskTransformer
from sbc.contracts import GripperCommand, MotionPlan
from sbc.tasks import Pick, Task


class PickTransformer(TaskTransformer):
    """Picks ``part`` from transfer location ``tl``.

    Steps: (to the point above the TL, if the robot is elsewhere), descend to the grasp
    pose, close the gripper on ``part``, ascend back to the point above the TL. The
    vertical moves pass through IK waypoints on the straight Cartesian line.
    """

    task_type = Pick

    def transform(self, task: Task, start_rad: np.ndarray) -> MotionPlan:
        """See :meth:`TaskTransformer.transform`; ends above the TL holding the part."""
        if not isinstance(task, Pick):
            raise self.wrong_task(task)
        taught = self.context.taught
        above = taught.tl_above(task.tl)
        via = taught.tl_descent(task.tl, task.part)
        grip = GripperCommand(True, task.part)
        return MotionPlan((task,), self.context.dip(start_rad, above, via, grip))
