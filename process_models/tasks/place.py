"""``place(part)``: descend to the part's mount pose, open the gripper, retreat up."""

from __future__ import annotations

import numpy as np

from process_models.contract import TaskTransformer
from sbc.contracts import GripperCommand, MotionPlan
from sbc.tasks import Place, Task


class PlaceTransformer(TaskTransformer):
    """Places ``part`` at its mount pose on the assembly station.

    Steps: (to the point above the mount pose, if the robot is elsewhere), descend to
    the mount pose, open the gripper (releasing ``part``), ascend back.
    """

    task_type = Place

    def transform(self, task: Task, start_rad: np.ndarray) -> MotionPlan:
        """See :meth:`TaskTransformer.transform`; ends above the mount pose, gripper open."""
        if not isinstance(task, Place):
            raise self.wrong_task(task)
        taught = self.context.taught
        above = taught.station_above(task.part)
        via = taught.station_descent(task.part)
        grip = GripperCommand(False, task.part)
        return MotionPlan((task,), self.context.dip(start_rad, above, via, grip))
