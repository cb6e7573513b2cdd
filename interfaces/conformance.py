"""Conformance check of an :class:`sbc.kernel.contracts.Interface` backend.

In the spirit of gymnasium's ``env_checker``: :func:`check_interface` drives a backend
through its contract and raises :class:`ConformanceError` with a message that names the
broken clause, the expected and the actual value. Every backend must pass it; a new
backend (a real robot driver) runs it first against its hardware-in-the-loop setup.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from sbc.kernel.contracts import (
    CellObservation,
    CollisionReport,
    Interface,
    JointState,
    ReportsCollisions,
    SampledSegment,
)
from sbc.kernel.errors import InterfaceError
from sbc.kernel.feed import PartFeed
from sbc.kernel.product import Product


class ConformanceError(InterfaceError):
    """A backend violates the :class:`~sbc.kernel.contracts.Interface` contract."""


def smooth_segment(
    joint_names: Sequence[str],
    start: Sequence[float] | NDArray[np.floating],
    end: Sequence[float] | NDArray[np.floating],
    duration_s: float,
    rate_hz: float = 100.0,
) -> SampledSegment:
    """A rest-to-rest segment from ``start`` to ``end`` with a cosine velocity profile.

    Used by the conformance check (and tests) to move a robot without a process model.
    """
    q0 = np.asarray(start, dtype=float)
    q1 = np.asarray(end, dtype=float)
    n = max(2, int(math.ceil(duration_s * rate_hz)) + 1)
    times = np.linspace(0.0, duration_s, n)
    s = 0.5 - 0.5 * np.cos(np.pi * times / duration_s)  # 0 -> 1, zero slope at both ends
    ds = 0.5 * np.pi / duration_s * np.sin(np.pi * times / duration_s)
    positions = q0 + np.outer(s, q1 - q0)
    velocities = np.outer(ds, q1 - q0)
    return SampledSegment(tuple(joint_names), times, positions, velocities)


def check_interface(
    iface: Interface,
    product: Product,
    *,
    tls: int,
    seed: int,
    home_rad: Sequence[float] | None = None,
    position_tol_rad: float = 2e-3,
    delta_rad: float = 0.05,
    belt_cycles: int = 4,
) -> None:
    """Drive ``iface`` through its contract; raise on the first violation.

    The backend must be freshly constructed (not yet connected). Checks, in order:
    ``close`` before ``connect`` is harmless; ``connect`` twice is harmless; a cell
    method before ``reset`` raises ``InterfaceError``; after ``reset(seed)`` the joint
    state has one entry per joint name (and is ``home_rad`` if given), the observation is
    the seeded belt with an empty station and an empty gripper; a small segment lands at
    its end state and advances the clock by at least its duration; a segment that does
    not start at the joint state is refused; the gripper opens and closes (on nothing)
    without inventing a part; ``advance_belt`` shifts TL k <- TL k-1 and takes TL 1 from
    the seeded :class:`~sbc.kernel.feed.PartFeed`; the clock never decreases; a backend that
    declares ``ReportsCollisions`` reports no collision after ``reset`` and after those
    small moves around home; a second
    ``reset`` (another seed, without reconnecting) starts the cell afresh at clock zero;
    ``close`` twice is harmless; a reconnect and ``reset(seed)`` restart the same cell.

    Args:
        iface: The backend under test (constructed, not connected).
        product: The product the backend was built for.
        tls: Number of transfer locations of the cell.
        seed: The seed of the checked run.
        home_rad: Expected joint positions after ``reset`` (skipped if None).
        position_tol_rad: Allowed joint error at the end of a segment.
        delta_rad: Joint displacement of the test segment.
        belt_cycles: How many belt advances to check.

    Raises:
        ConformanceError: naming the violated clause.
    """
    n = product.n_parts
    try:
        iface.close()
    except Exception as exc:
        raise ConformanceError(
            f"close() before connect() must be harmless, raised {exc!r}"
        ) from exc
    iface.connect()
    try:
        iface.connect()
    except Exception as exc:
        raise ConformanceError(f"a second connect() must be harmless, raised {exc!r}") from exc
    try:
        try:
            iface.observe()
        except InterfaceError:
            pass
        else:
            raise ConformanceError("observe() before reset(seed) must raise InterfaceError")
        # Another run first: the checked run must not depend on what came before.
        iface.reset(seed + 1)
        iface.advance_belt()
        iface.reset(seed)
        feed = PartFeed(n, tls, seed)
        names = tuple(iface.joint_names)
        _require(len(names) > 0, "joint_names must not be empty")
        _require(len(set(names)) == len(names), f"joint_names must be unique, got {names}")
        js = _check_joint_state(iface, names)
        if home_rad is not None:
            _require_close(js.positions_rad, home_rad, position_tol_rad, "joint state after reset")
        t0 = _check_clock(iface, None, "after reset")
        _require(abs(t0) < 1e-9, f"sim_time_s after reset must be 0, got {t0}")

        initial = feed.initial()
        obs = _check_observation(iface, product, tls)
        _require(
            obs.tl_parts == initial,
            f"initial belt must be PartFeed(seed={seed}).initial() = {initial}, got {obs.tl_parts}",
        )
        _require(obs.mounted_parts == (), f"station must start empty, got {obs.mounted_parts}")
        _require(obs.held_part == 0, f"gripper must start empty, got part {obs.held_part}")
        _check_collisions(iface, "after reset")

        # A small rest-to-rest segment must land at its end state.
        start = np.asarray(js.positions_rad, dtype=float)
        signs = np.where(np.arange(len(names)) % 2 == 0, 1.0, -1.0)
        end = start + signs * delta_rad
        seg = smooth_segment(names, start, end, duration_s=0.5)
        iface.execute_segment(seg)
        js = _check_joint_state(iface, names)
        _require_close(
            js.positions_rad, end, position_tol_rad, "joint state at the end of a segment"
        )
        t1 = _check_clock(iface, t0, "after execute_segment")
        _require(
            t1 - t0 >= seg.duration_s - 1e-6,
            f"execute_segment must advance the clock by >= {seg.duration_s} s, advanced {t1 - t0}",
        )
        far = smooth_segment(names, start, end, duration_s=0.5)  # starts away from the robot
        try:
            iface.execute_segment(far)
        except InterfaceError:
            pass
        else:
            raise ConformanceError("a segment that does not start at the joint state was accepted")
        back = smooth_segment(names, js.positions_rad, start, duration_s=0.5)
        iface.execute_segment(back)
        t1 = _check_clock(iface, t1, "after the return segment")

        # Gripper: closing over nothing must not invent a held part.
        iface.close_gripper(0)
        obs = _check_observation(iface, product, tls)
        _require(obs.held_part == 0, f"close_gripper over no part reported part {obs.held_part}")
        iface.open_gripper()
        obs = _check_observation(iface, product, tls)
        _require(obs.held_part == 0, f"open_gripper left part {obs.held_part} in the gripper")
        t1 = _check_clock(iface, t1, "after gripper commands")

        # Belt: TL k <- TL k-1, TL 1 from the seeded feed.
        belt = obs.tl_parts
        _require(belt == initial, f"gripper commands changed the belt from {initial} to {belt}")
        for cycle in range(1, belt_cycles + 1):
            iface.advance_belt()
            expected = (feed.next_part(), *belt[:-1])
            obs = _check_observation(iface, product, tls)
            _require(
                obs.tl_parts == expected,
                f"advance_belt #{cycle}: belt {belt} must become {expected}, got {obs.tl_parts}",
            )
            belt = obs.tl_parts
            t1 = _check_clock(iface, t1, f"after advance_belt #{cycle}")
        _check_collisions(iface, "after the small moves around home")
    finally:
        iface.close()
    try:
        iface.close()
    except Exception as exc:
        raise ConformanceError(f"a second close() must be harmless, raised {exc!r}") from exc

    # A reconnect and the same seed give the same cell.
    iface.connect()
    try:
        iface.reset(seed)
        t = _check_clock(iface, None, "after reconnect")
        _require(abs(t) < 1e-9, f"sim_time_s after reconnect must be 0, got {t}")
        obs = _check_observation(iface, product, tls)
        _require(
            obs.tl_parts == initial and obs.mounted_parts == (),
            f"reconnect must restart from the seeded belt {initial} and an empty station, "
            f"got {obs.tl_parts} / {obs.mounted_parts}",
        )
    finally:
        iface.close()


def _check_collisions(iface: Interface, when: str) -> None:
    """A backend that declares :class:`~sbc.kernel.contracts.ReportsCollisions` reports a
    :class:`~sbc.kernel.contracts.CollisionReport` with no collision (none happened yet)."""
    if not isinstance(iface, ReportsCollisions):
        return
    report = iface.collision_report()
    _require(
        isinstance(report, CollisionReport),
        f"collision_report() must return a CollisionReport, got {type(report).__name__}",
    )
    _require(
        report.collisions == 0 and report.pairs == (),
        f"{when}: collision_report() must show no collision, got {report.collisions} "
        f"({report.pairs})",
    )


def _require(ok: bool, message: str) -> None:
    if not ok:
        raise ConformanceError(message)


def _require_close(
    actual: Sequence[float] | NDArray[np.floating],
    expected: Sequence[float] | NDArray[np.floating],
    tol: float,
    what: str,
) -> None:
    a = np.asarray(actual, dtype=float)
    e = np.asarray(expected, dtype=float)
    err = float(np.max(np.abs(a - e))) if a.size else 0.0
    _require(
        a.shape == e.shape and err <= tol,
        f"{what}: expected {np.round(e, 4).tolist()} within {tol} rad, got "
        f"{np.round(a, 4).tolist()} (max error {err:.3g} rad)",
    )


def _check_joint_state(iface: Interface, names: tuple[str, ...]) -> JointState:
    js = iface.read_joint_state()
    _require(isinstance(js, JointState), f"read_joint_state must return JointState, got {js!r}")
    _require(
        len(js.positions_rad) == len(names) and len(js.velocities_rad_s) == len(names),
        f"joint state must have {len(names)} positions and velocities (one per joint name), "
        f"got {len(js.positions_rad)} and {len(js.velocities_rad_s)}",
    )
    _require(
        all(math.isfinite(x) for x in (*js.positions_rad, *js.velocities_rad_s)),
        f"joint state must be finite, got {js}",
    )
    return js


def _check_observation(iface: Interface, product: Product, tls: int) -> CellObservation:
    obs = iface.observe()
    n = product.n_parts
    _require(isinstance(obs, CellObservation), f"observe must return CellObservation, got {obs!r}")
    _require(
        isinstance(obs.tl_parts, tuple) and len(obs.tl_parts) == tls,
        f"observation.tl_parts must be a tuple of {tls} part numbers, got {obs.tl_parts!r}",
    )
    _require(
        all(type(p) is int and 0 <= p <= n for p in obs.tl_parts),
        f"observation.tl_parts must hold ints in 0..{n}, got {obs.tl_parts!r}",
    )
    m = obs.mounted_parts
    _require(
        isinstance(m, tuple)
        and all(type(p) is int and 1 <= p <= n for p in m)
        and list(m) == sorted(set(m)),
        f"observation.mounted_parts must be ascending unique ints in 1..{n}, got {m!r}",
    )
    _require(
        type(obs.held_part) is int and 0 <= obs.held_part <= n,
        f"observation.held_part must be an int in 0..{n}, got {obs.held_part!r}",
    )
    return obs


def _check_clock(iface: Interface, previous: float | None, when: str) -> float:
    t = iface.sim_time_s
    _require(
        isinstance(t, float) and math.isfinite(t), f"sim_time_s {when} must be a float, got {t!r}"
    )
    if previous is not None:
        _require(t >= previous, f"clock went backwards {when}: {previous} -> {t}")
    return t
