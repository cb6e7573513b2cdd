"""Conveyor tracking: a Pick&Place from a continuous belt as an interception of a moving part.

On a continuous belt (``belt.mode = "continuous"``) the part keeps moving at
``v = pitch / cycle_s`` along the belt while the robot works. A Pick&Place decided at a
belt tick (the part exactly on TL k) is planned as

1. **approach**: a rest-to-rest transit to the point above where the part will be when
   the robot is above it (``b0`` along the belt from TL k); ``b0`` depends on the
   transit's own duration, so it is found by fixed-point iteration (a few plans);
2. **tracking** in the belt's frame: the indexed pick at TL k (descent, close, ascent:
   the collision-checked ruckig segments of :meth:`PlanningContext.path`) with the
   belt's displacement added to every TCP pose, solved by IK every
   :data:`SAMPLE_S`. The displacement's speed ramps smoothly (smoothstep, over
   :data:`RAMP_S`, while the TCP is still ``approach_height_m`` above the part) from 0
   to ``v``, stays ``v`` through the descent, the gripper's closing and the ascent, and
   ramps back to 0 above the belt, so the gripper stands still relative to the part
   while it closes (the close is a :class:`GripperCommand` whose ``motion`` follows the
   belt) and every segment is continuous in position and velocity;
3. the transit to the mount pose and the place, as on an indexed belt.

Collision checks: the relative motion of the gripper and the held part against the
parts on the belt is exactly the indexed pick's at TL k (every belt part moves by the
same displacement), which :meth:`PlanningContext.path` checks in the state's scene; the
world-frame tracking motion is checked against the static cell and the mounted parts
(belt slots off) at every sample pair with the fine contact step. The approach transit
is checked with the parts where they stand at the decision (the parts move below the
approach height meanwhile).

A part that would reach the belt's end (``margin_m`` beyond TL c, less half its length
along the belt) before the gripper has closed on it cannot be intercepted: the action is
refused with :class:`sbc.kernel.errors.ForbiddenTaskError` before any motion is planned
beyond the approach, and the time-aware model marks it not permitted
(:func:`process_models.timing.task_times`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from process_models.collision import Allowance, Scene
from process_models.ik import solve_ik
from process_models.layout import CellLayout
from process_models.planning import PlanningContext, Step, scene_after, scene_before
from process_models.timing import plan_end
from sbc.kernel.contracts import GripperCommand, MotionPlan, SampledSegment, TrajectorySegment
from sbc.kernel.errors import ForbiddenTaskError, PlanningError
from sbc.kernel.tasks import Move, Pick

__all__ = ["RAMP_S", "SAMPLE_S", "BeltMotion", "Interception", "belt_motion", "plan_interception"]

#: Seconds over which the tracking speed ramps from 0 to the belt's (and back), with
#: the TCP above the part: 0.2 s keeps the added TCP acceleration at 1.5 v / 0.2 s
#: (0.75 m/s^2 at 0.1 m/s), far within the arm's limits.
RAMP_S = 0.2
#: Sample interval [s] of the tracking segments (IK per sample; the backends interpolate
#: linearly, and 10 ms at 0.1 m/s is 1 mm of belt travel per sample).
SAMPLE_S = 0.01
#: Fixed-point iterations allowed for the approach's end point, and the timing error
#: [s] at which it has converged (0.1 ms: 0.01 mm of belt travel at 0.1 m/s).
_ITERATIONS = 12
_CONVERGED_S = 1e-4


@dataclass(frozen=True)
class BeltMotion:
    """How a continuous belt moves its parts.

    Attributes:
        speed_m_s: ``pitch / cycle_s``.
        direction: Unit vector of travel (TL 1 -> TL c).
        end_m: Distance along the belt from TL 1 to the belt's end (TL c + margin).
        pitch_m: Distance between neighbouring TLs.
    """

    speed_m_s: float
    direction: np.ndarray
    end_m: float
    pitch_m: float

    def travel_before_end_m(self, layout: CellLayout, tl: int, part: int) -> float:
        """How far ``part`` on TL ``tl`` may travel before its front edge leaves the belt."""
        size = np.asarray(layout.part_geometry(part).size_m, dtype=float)
        half = 0.5 * float(np.abs(self.direction) @ size)
        return self.end_m - (tl - 1) * self.pitch_m - half


def belt_motion(layout: CellLayout) -> BeltMotion | None:
    """The belt's motion (None for an indexed belt, which waits for the robot)."""
    if layout.belt_mode != "continuous":
        return None
    d = np.asarray(layout.belt_direction, dtype=float)
    d = d / float(np.linalg.norm(d))
    pitch = float(layout.belt_pitch_m)
    # The belt box spans the TLs and a margin beyond TL 1 and TL c (process_models.layout).
    margin = 0.5 * (float(layout.belt.size_m[0]) - (layout.tls - 1) * pitch)
    end = (layout.tls - 1) * pitch + margin
    return BeltMotion(pitch / float(layout.belt_cycle_s), d, end, pitch)


@dataclass(frozen=True)
class Interception:
    """Timing of one interception (for tests and messages).

    Attributes:
        approach_s: Plan time at which the tracking starts (end of the approach).
        grasp_s: Plan time at which the gripper starts closing (the TCP at the part).
        closed_s: Plan time at which it has closed (the part lifted from then on).
        offset_m: How far the part has travelled from TL k when the gripper has closed.
        limit_m: How far it could travel before leaving the belt.
    """

    approach_s: float
    grasp_s: float
    closed_s: float
    offset_m: float
    limit_m: float


def _smooth_travel(t: float, total: float, v: float) -> float:
    """Belt-frame displacement [m] added at tracking time ``t`` (see the module doc)."""
    r = RAMP_S

    def ramp(x: float) -> float:  # integral of smoothstep over [0, x] (x in 0..1)
        return x**3 - 0.5 * x**4

    t = min(max(t, 0.0), total)
    if t <= r:
        return v * r * ramp(t / r)
    if t >= total - r:
        return v * (total - r) - v * r * ramp((total - t) / r)
    return v * (0.5 * r + (t - r))


class _Timeline:
    """A joint trajectory made of steps one after another (segments and holds)."""

    def __init__(self) -> None:
        self.pieces: list[tuple[float, float, Callable[[float], np.ndarray]]] = []
        self.end = 0.0

    def hold(self, q: np.ndarray, duration: float) -> None:
        def still(_t: float, q: np.ndarray = q) -> np.ndarray:
            return q

        self.pieces.append((self.end, duration, still))
        self.end += duration

    def segments(self, steps: Sequence[Step]) -> None:
        for s in steps:
            if isinstance(s, GripperCommand):
                raise PlanningError("interception: a gripper event inside a relative move")

            def move(t: float, s: TrajectorySegment = s) -> np.ndarray:
                return np.asarray(s.sample(t)[0], dtype=float)

            self.pieces.append((self.end, float(s.duration_s), move))
            self.end += float(s.duration_s)

    def at(self, t: float) -> np.ndarray:
        for t0, d, fn in self.pieces:
            if t <= t0 + d:
                return np.asarray(fn(max(0.0, t - t0)), dtype=float)
        t0, d, fn = self.pieces[-1]
        return np.asarray(fn(d), dtype=float)


def plan_interception(
    ctx: PlanningContext,
    tl: int,
    part: int,
    start: np.ndarray,
    scene: Scene,
    gripper_s: float,
    moving: BeltMotion,
) -> tuple[MotionPlan, Interception]:
    """Plan the ``move tl:K`` and ``pick`` of a Pick&Place on a continuous belt.

    Args:
        ctx: The planning context.
        tl: The TL the part stands on at the decision (a belt tick).
        part: The part.
        start: Where the robot is at the decision, at rest.
        scene: The cell at the decision.
        gripper_s: The gripper's actuation time (the tracked close lasts it).
        moving: The belt's motion.

    Returns:
        The plan of the two tasks (ending above the belt, at rest, holding the part) and
        its timing.

    Raises:
        ForbiddenTaskError: if the part leaves the belt before the gripper has closed.
        PlanningError: if a move collides or a pose is out of reach.
    """
    taught, lay = ctx.taught, ctx.layout
    v, d = moving.speed_m_s, moving.direction
    what = f"pick(tl={tl}, part={part}) on the moving belt"
    pick = Pick(tl, part)
    before = scene_before(pick, scene)
    after = scene_after(pick, before)
    above = taught.tl_above(tl)
    via = taught.tl_descent(tl, part)
    slot = ("tl", tl, part)
    # The pick relative to the belt: the indexed one at TL k, checked in the state's scene.
    down, q_at = ctx.path(above, *via, what=f"{what}: descent", scene=before, contact=True,
                          allowance=Allowance(gripper=frozenset({slot})))  # fmt: skip
    up, _ = ctx.path(q_at, *via[-2::-1], above, what=f"{what}: ascent", scene=after,
                     contact=True, allowance=Allowance(held=frozenset({"belt"})))  # fmt: skip
    rel = _Timeline()
    rel.hold(above, RAMP_S)
    rel.segments(down)
    grasp_rel = rel.end
    rel.hold(q_at, gripper_s)
    closed_rel = rel.end
    rel.segments(up)
    rel.hold(above, RAMP_S)
    total = rel.end
    limit = moving.travel_before_end_m(lay, tl, part)

    # The approach: its end point depends on its own duration (fixed point).
    top = np.asarray(ctx.robot.fk(above), dtype=float)  # the taught point above TL k
    t0 = _seconds(ctx.path(start, above, what=what, scene=before)[0])
    approach: list[Step] = []
    q_a = above
    for _ in range(_ITERATIONS):
        b0 = v * (t0 + 0.5 * RAMP_S)
        offset = v * (t0 + closed_rel)
        if offset > limit:
            raise ForbiddenTaskError(
                f"{what}: part {part} would travel {offset * 1000:.0f} mm from TL {tl} "
                f"before the gripper closes, but leaves the belt after {limit * 1000:.0f} mm "
                f"(belt.margin_m of {lay.source})"
            )
        q_a = _shifted(ctx, top, b0 * d, above, f"above the moving part {part} (TL {tl})")
        approach, _ = ctx.path(start, q_a, what=f"{what}: approach", scene=before)
        t1 = _seconds(approach)
        if abs(t1 - t0) <= _CONVERGED_S:
            t0 = t1
            break
        t0 = t1
    else:
        raise PlanningError(f"{what}: the approach's timing did not converge (layout {lay.source})")
    b0 = v * (t0 + 0.5 * RAMP_S)

    # The tracking motion in the world: IK of every relative TCP pose plus the belt's travel.
    fk = ctx.robot.fk
    times = np.linspace(0.0, total, max(2, math.ceil(total / SAMPLE_S) + 1))
    times = np.unique(np.concatenate([times, [grasp_rel, closed_rel]]))
    qs = []
    q_prev = q_a
    for t in times:
        pose = np.array(fk(rel.at(float(t))), dtype=float)
        travel = b0 + _smooth_travel(float(t), total, v)
        pose[:3, 3] += travel * d
        q_prev = solve_ik(ctx.robot, pose, q_prev, f"{what} at {t:.2f} s", turn=False)
        qs.append(q_prev)
    q_arr = np.array(qs)
    q_arr[0] = q_a  # the same pose as the approach's end (IK from it): exactly it
    vel = np.gradient(q_arr, times, axis=0)
    vel[0] = 0.0
    vel[-1] = 0.0
    names = tuple(ctx.robot.joint_names)
    i_g = int(np.searchsorted(times, grasp_rel))
    i_c = int(np.searchsorted(times, closed_rel))

    def seg(i: int, j: int) -> SampledSegment:
        return SampledSegment(names, times[i : j + 1] - times[i], q_arr[i : j + 1],
                              vel[i : j + 1], contact_move=True)  # fmt: skip

    static = Scene((0,) * lay.tls, before.mounted, 0)
    held = Scene((0,) * lay.tls, before.mounted, part)
    _check_samples(ctx, q_arr[: i_c + 1], static, Allowance(), f"{what}: tracking descent")
    _check_samples(ctx, q_arr[i_c:], held, Allowance(held=frozenset({"belt"})),
                   f"{what}: tracking ascent")  # fmt: skip
    steps: tuple[Step, ...] = (
        seg(0, i_g),
        GripperCommand(True, part, motion=seg(i_g, i_c)),
        seg(i_c, len(times) - 1),
    )
    plan = MotionPlan.of(Move(f"tl:{tl}"), approach).then(MotionPlan.of(pick, steps))
    timing = Interception(t0, t0 + grasp_rel, t0 + closed_rel, v * (t0 + closed_rel), limit)
    return plan, timing


def plan_pick_place(
    ctx: PlanningContext,
    tl: int,
    part: int,
    start: np.ndarray,
    scene: Scene,
    gripper_s: float,
    moving: BeltMotion,
    plan_rest: Callable[[np.ndarray, Scene], MotionPlan],
) -> MotionPlan:
    """A whole Pick&Place on a continuous belt: :func:`plan_interception`, then
    ``plan_rest(q, scene)`` (the transit to the mount pose and the place) from where the
    tracking ended, in the cell after the pick."""
    plan, _ = plan_interception(ctx, tl, part, start, scene, gripper_s, moving)
    end = plan_end(plan, start)
    after = scene_after(Pick(tl, part), scene_before(Pick(tl, part), scene))
    return plan.then(plan_rest(end, after))


def _seconds(steps: Sequence[Step]) -> float:
    return float(sum(s.duration_s for s in steps if not isinstance(s, GripperCommand)))


def _shifted(
    ctx: PlanningContext, pose: np.ndarray, shift: np.ndarray, seed: np.ndarray, name: str
) -> np.ndarray:
    target = np.array(pose, dtype=float)
    target[:3, 3] += shift
    return solve_ik(ctx.robot, target, seed, name)


def _check_samples(
    ctx: PlanningContext, qs: np.ndarray, scene: Scene, allowance: Allowance, what: str
) -> None:
    for qa, qb in zip(qs[:-1], qs[1:], strict=True):
        hit = ctx.checker.line(qa, qb, scene, True, allowance)
        if hit is not None:
            raise PlanningError(f"{what}: the move hits {hit} (layout {ctx.layout.source})")
