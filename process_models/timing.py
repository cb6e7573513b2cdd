"""Robot time from the process model: the table the time-aware model runs on.

Every figure here comes from the process model's public planning API: a Pick&Place
(``move tl:k``, ``pick``, ``move station:p``, ``place``) is planned with
:meth:`ProcessModel.plan_action` and the ``stop`` with :meth:`ProcessModel.plan_stop`,
and a plan's robot time is its :attr:`~sbc.kernel.contracts.MotionPlan.duration_s` (the
trajectory segments) plus the robot's gripper time per gripper event of the plan. Where a plan
ends is read from its last segment (``sample(duration_s)``), so nothing depends on how
the planner chooses its path (detours, collision checks): whatever it plans is what is
timed. The start points are explained in :mod:`sbc.kernel.timing`.
"""

from __future__ import annotations

import numpy as np

from sbc.kernel.contracts import CellObservation, GripperCommand, MotionPlan
from sbc.kernel.errors import CellError, ForbiddenTaskError
from sbc.kernel.timing import BeltClock, CellTiming, TaskTimes

__all__ = [
    "PlannedClock",
    "cell_timing",
    "last_parts",
    "pick_place_state",
    "plan_end",
    "plan_seconds",
    "task_times",
]


def plan_seconds(plan: MotionPlan, gripper_s: float) -> float:
    """Robot time of a plan: its segments plus ``gripper_s`` per gripper event."""
    grips = sum(1 for s in plan.steps if isinstance(s, GripperCommand))
    return float(plan.duration_s) + grips * float(gripper_s)


def plan_end(plan: MotionPlan, start: np.ndarray) -> np.ndarray:
    """The joint configuration where a plan leaves the robot (``start`` if it moves not)."""
    q = np.asarray(start, dtype=float)
    for step in plan.steps:
        seg = step.motion if isinstance(step, GripperCommand) else step
        if seg is not None:
            q = np.asarray(seg.sample(seg.duration_s)[0], dtype=float)
    return q


def pick_place_state(product, tls: int, tl: int, part: int) -> tuple[int, ...]:  # noqa: ANN001
    """The cell in which a Pick&Place of ``part`` from TL ``tl`` is timed: exactly the
    parts it needs mounted (its prerequisites), nothing else on the belt."""
    need = product.prerequisite_masks[part - 1]
    head = tuple(p if need >> (p - 1) & 1 else 0 for p in range(1, product.n_parts + 1))
    belt = tuple(part if k == tl else 0 for k in range(1, tls + 1))
    return head + belt


def task_times(pm) -> TaskTimes:  # noqa: ANN001  (a process_models.ProcessModel)
    """Plan every Pick&Place and stop of ``pm``'s cell and time them.

    Only the public API is used: ``plan_action`` (which checks the rules and plans in the
    scene of the state it is given), ``state_vector`` and ``plan_stop``. A Pick&Place of
    part p from TL k is planned in the cell of :func:`pick_place_state`; with a
    collision-aware planner another assembly or belt could need another path, which a
    line run with planned durations (``robot.durations = "planned"``) measures. Costs
    ``3 c n`` Pick&Place plans.
    """
    n, c = pm.product.n_parts, pm.tls
    grip = float(getattr(pm.robot, "gripper_actuation_s", 0.0))
    home = np.asarray(pm.home_configuration_rad, dtype=float)
    # Above each mount pose: where a Pick&Place of that part ends.
    above = [plan_end(_first_plan(pm, p, home), home) for p in range(1, n + 1)]
    pp = np.zeros((2, c, n))
    ok = np.ones((2, c, n), dtype=bool)
    for k in range(1, c + 1):
        for p in range(1, n + 1):
            state = pick_place_state(pm.product, c, k, p)
            for f, start in ((0, above[p - 1]), (1, home)):
                try:
                    pp[f, k - 1, p - 1] = plan_seconds(pm.plan_action(k, state, start), grip)
                except ForbiddenTaskError:
                    # The state is permitted by the rules: on a continuous belt the part
                    # leaves the belt before the robot can grasp it (not permitted).
                    ok[f, k - 1, p - 1] = False
    stop = np.zeros(n)  # 0 for a part that is never the last (the entry is never read)
    done = CellObservation(tl_parts=(0,) * c, mounted_parts=tuple(range(1, n + 1)))
    finished = pm.state_vector(done)  # the stop is checked in the cell of the finished module
    for p in last_parts(pm.product):
        stop[p - 1] = plan_seconds(pm.plan_stop(finished, above[p - 1]), grip)
    return TaskTimes(pp, stop, ok)


def _first_plan(pm, part: int, home: np.ndarray) -> MotionPlan:  # noqa: ANN001
    """A Pick&Place of ``part`` from home (the first TL the robot can intercept it on)."""
    c = pm.tls
    for k in range(1, c + 1):
        try:
            return pm.plan_action(k, pick_place_state(pm.product, c, k, part), home)
        except ForbiddenTaskError:
            continue
    raise CellError(
        f"{pm.layout.source}: part {part} leaves the continuous belt before the robot can "
        "grasp it from any TL (field 'belt.margin_m' too short, or 'belt.cycle_s' too short)"
    )


def last_parts(product) -> list[int]:  # noqa: ANN001
    """The parts that can complete a module: none of the others needs them."""
    needed = 0
    for mask in product.prerequisite_masks:
        needed |= mask
    return [p for p in range(1, product.n_parts + 1) if not needed >> (p - 1) & 1]


def cell_timing(pm, belt: BeltClock | None = None) -> CellTiming:  # noqa: ANN001
    """The belt clock of ``pm``'s layout (or ``belt``) and its task times."""
    lay = pm.layout
    if belt is None:
        belt = BeltClock(lay.belt_mode, lay.belt_cycle_s)
    source = f"{lay.source}, robot {pm.robot.name}"
    return CellTiming(belt, task_times(pm), source)


class PlannedClock:
    """Robot seconds planned from where the robot really is (a ``sbc.kernel.timing.RobotClock``).

    Every Pick&Place is planned by the process model from the joint configuration the
    previous plan ended at, so the start point the time-aware model has to assume
    (:mod:`sbc.kernel.timing`) is replaced by the true one; a line run with it shows how much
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
        n, c = self.pm.product.n_parts, self.pm.tls
        # the stop is checked in the cell of the finished module (belt not known here)
        finished = self.pm.state_vector(CellObservation((0,) * c, tuple(range(1, n + 1))))
        plan = self.pm.plan_stop(finished, self.q)
        self.q = self.home
        return plan_seconds(plan, self.gripper_s)
