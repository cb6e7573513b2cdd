"""``pick(tl, part)``: descend at the TL, close the gripper on the part, retreat up."""

from __future__ import annotations

import numpy as np

from process_models.collision import Allowance, Scene
from process_models.contract import TaskTransformer
from process_models.planning import scene_after, scene_before
from sbc.kernel.contracts import GripperCommand, MotionPlan
from sbc.kernel.tasks import Pick, Task


class PickTransformer(TaskTransformer):
    """Picks ``part`` from transfer location ``tl``.

    Steps: (to the point above the TL, if the robot is elsewhere), descend to the grasp
    pose, close the gripper on ``part``, ascend back to the point above the TL. The
    vertical moves pass through IK waypoints on the straight Cartesian line. The descent
    may touch the part, the ascent may lift it off the belt; nothing else may touch.
    """

    task_type = Pick

    def transform(
        self, task: Task, start_rad: np.ndarray, scene: Scene | None = None
    ) -> MotionPlan:
        """See :meth:`TaskTransformer.transform`; ends above the TL holding the part."""
        if not isinstance(task, Pick):
            raise self.wrong_task(task)
        ctx = self.context
        taught = ctx.taught
        above = taught.tl_above(task.tl)
        via = taught.tl_descent(task.tl, task.part)
        grip = GripperCommand(True, task.part)
        before = scene_before(task, ctx.empty_scene if scene is None else scene)
        after = scene_after(task, before)
        slot = ("tl", task.tl, task.part)
        steps = ctx.dip(
            start_rad,
            above,
            via,
            grip,
            f"pick(tl={task.tl}, part={task.part})",
            before,
            after,
            down=Allowance(gripper=frozenset({slot})),
            up=Allowance(held=frozenset({"belt"})),
        )
        return MotionPlan.of(task, steps)
