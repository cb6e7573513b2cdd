"""Robot time from the process model: the table the time-aware model runs on.

Every figure here comes from the process model's public planning API: the tasks of a
Pick&Place (``move tl:k``, ``pick``, ``move station:p``, ``place``) and the ``stop`` are
planned with :meth:`ProcessModel.plan_tasks` / :meth:`ProcessModel.plan_stop`, and a
plan's robot time is its :attr:`~sbc.contracts.MotionPlan.duration_s` (the ruckig
segments) plus the robot's gripper time per gripper event of the plan. Where a plan
ends is read from its last segment (``sample(duration_s)``), so nothing depends on how
the planner chooses its path (detours, collision checks): whatever it plans is what is
timed. The start points are explained in :mod:`sbc.timing`.
"""

from __future__ import annotations

import numpy as np

from sbc.contracts import GripperCommand, MotionPlan
from sbc.tasks import Move, pick_place_tasks
from sbc.timing import BeltClock, CellTiming, TaskTimes

__all__ = ["PlannedClock", "cell_timing", "plan_end", "plan_seconds", "task_times"]


def plan_seconds(plan: MotionPlan, gripper_s: float) -> float:
    """Robot time of a plan: its segments plus ``gripper_s`` per gripper event."""
    grips = sum(1 for s in plan.steps if isinstance(s, GripperCommand))
    return float(plan.duration_s) + grips * float(gripper_s)


def plan_end(plan: MotionPlan, start: np.ndarray) -> np.ndarray:
    """The joint configuration where a plan leaves the robot (``start`` if it moves not)."""
    q = np.asarray(start, dtype=float)
    for step in plan.steps:
        if not isinstance(step, GripperCommand):
            q = np.asarray(step.sample(step.duration_s)[0], dtype=float)
    return q


def task_times(pm) -> TaskTimes:  # noqa: ANN001  (a process_models.ProcessModel)
    """Plan every Pick&Place and stop of ``pm``'s cell and time them.

    Costs ``3 c n`` Pick&Place plans (about 1 ms each), e.g. 0.07 s for the module on
    three TLs.
    """
    n, c = pm.product.n_parts, pm.tls
    grip = float(getattr(pm.robot, "gripper_actuation_s", 0.0))
    home = np.asarray(pm.home_configuration_rad, dtype=float)
    # Above each mount pose: where a Pick&Place of that part ends.
    above = [plan_end(pm.plan_task(Move(f"station:{p}"), home), home) for p in range(1, n + 1)]
    pp = np.zeros((2, c, n))
    for k in range(1, c + 1):
        for p in range(1, n + 1):
            tasks = pick_place_tasks(k, p)
            pp[0, k - 1, p - 1] = plan_seconds(pm.plan_tasks(tasks, above[p - 1]), grip)
            pp[1, k - 1, p - 1] = plan_seconds(pm.plan_tasks(tasks, home), grip)
    stop = np.array([plan_seconds(pm.plan_stop(above[p]), grip) for p in range(n)])
    return TaskTimes(pp, stop)


def cell_timing(pm, belt: BeltClock | None = None) -> CellTiming:  # noqa: ANN001
    """The belt clock of ``pm``'s layout (or ``belt``) and its task times."""
    lay = pm.layout
    if belt is None:
        belt = BeltClock(lay.belt_mode, lay.belt_cycle_s)
    source = f"{lay.source}, robot {pm.robot.name}"
    return CellTiming(belt, task_times(pm), source)


class PlannedClock:
    """Robot seconds planned from where the robot really is (a ``sbc.timing.RobotClock``).

    Every Pick&Place is planned by the process model from the joint configuration the
    previous plan ended at, so the start point the time-aware model has to assume
    (:mod:`sbc.timing`) is replaced by the true one; a line run with it shows how much
    that assumption costs. A ``stop`` returns the robot home.

    Args:
        pm: The process model (its public ``plan_action``/``plan_stop``).
    """

    def __init__(self, pm) -> None:  # noqa: ANN001
        self.pm = pm
        self.gripper_s = float(getattr(pm.robot, "gripper_actuation_s", 0.0))
        self.home = np.asarray(pm.home_configuration_rad, dtype=float)
        self.q = self.home

    def reset(self) -> None:
        self.q = self.home

    def pick_place_s(self, state, action: int) -> float:  # noqa: ANN001
        plan = self.pm.plan_action(int(action), tuple(int(v) for v in state), self.q)
        self.q = plan_end(plan, self.q)
        return plan_seconds(plan, self.gripper_s)

    def stop_s(self, part: int) -> float:
        plan = self.pm.plan_stop(self.q)
        self.q = self.home
        return plan_seconds(plan, self.gripper_s)
