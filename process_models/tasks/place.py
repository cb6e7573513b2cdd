"""``place(part)``: descend to the part's mount pose, open the gripper, retreat up."""

from __future__ import annotations

import numpy as np

from process_models.collision import Allowance, Scene
from process_models.contract import TaskTransformer
from process_models.planning import scene_after, scene_before
from sbc.kernel.contracts import GripperCommand, MotionPlan
from sbc.kernel.tasks import Place, Task


class PlaceTransformer(TaskTransformer):
    """Places ``part`` at its mount pose on the assembly station.

    Steps: (to the point above the mount pose, if the robot is elsewhere), descend to
    the mount pose, open the gripper (releasing ``part``), ascend back. The part may
    touch what it is set down on; the open gripper may touch it on the way up.
    """

    task_type = Place

    def transform(
        self, task: Task, start_rad: np.ndarray, scene: Scene | None = None
    ) -> MotionPlan:
        """See :meth:`TaskTransformer.transform`; ends above the mount pose, gripper open."""
        if not isinstance(task, Place):
            raise self.wrong_task(task)
        ctx = self.context
        taught = ctx.taught
        above = taught.station_above(task.part)
        via = taught.station_descent(task.part)
        grip = GripperCommand(False, task.part)
        before = scene_before(task, ctx.empty_scene if scene is None else scene)
        after = scene_after(task, before)
        support = ctx.layout.supports(task.part)
        steps = ctx.dip(
            start_rad,
            above,
            via,
            grip,
            f"place(part={task.part})",
            before,
            after,
            down=Allowance(held=frozenset(support)),
            up=Allowance(gripper=frozenset({("mount", task.part)})),
        )
        return MotionPlan.of(task, steps)
