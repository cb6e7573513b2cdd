"""Fast, exact checks of a straight joint-space segment: conservative advancement on the
sample grid of :mod:`process_models.collision`.

:func:`process_models.collision.scan_line` checks a line ``qa -> qb`` at ``N + 1`` evenly
spaced samples (``N`` from the travel bound of the module docstring there) and reports the
first sample at which an active pair is within its security margin. Checking every sample
costs ~80 us each, 10-50 ms a line. :func:`scan_segment` gives the *same answer* while
visiting few samples: at a visited sample it measures each due pair's distance ``d``; the
pair cannot come within its margin ``m`` before the line parameter has advanced by
``(d - m) / v``, where ``v`` bounds how fast the two bodies can approach each other along
the line, so every grid sample before that is skipped for that pair.

The approach speed ``v`` of a pair (per unit line parameter) is the travel bound of the
joints *between* its two bodies: a body on arm link ``a`` and one on link ``b > a`` (or a
static body, ``a = -1``) move relative to each other only through joints ``a+1 .. b``, and
joint ``j`` moves any point by at most ``|dq_j| * R_j`` (``R_j``: the world's joint radii).
Pairs far apart, and robot pairs on neighbouring links, are skipped over most of a line.
A pair whose distance is within :data:`TOLERANCE_M` of its margin is decided by coal's
collision test with that margin, exactly as the full scan decides it.

Broad phase. A visit does not ask coal for every due pair: the distance of the two
bodies' bounding spheres (centre and half-diagonal of each geometry's local bounding box)
bounds the pair's distance from below, and a lower bound is as good as the distance for
the advancement (the pair is skipped less far, never wrongly). Only pairs whose spheres
come within :data:`SPHERE_EXACT_M` of their margin get coal's distance. Most pairs of a
crowded cell (every part on every TL against every link) are far apart, so this cuts the
distance calls of a line several-fold and changes no answer.
"""

from __future__ import annotations

import math
import weakref
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from process_models.collision_world import CollisionData, CollisionWorld

#: Distances within this of a pair's margin are decided by the collision test itself
#: (covers coal's distance tolerance).
TOLERANCE_M = 1e-4

#: Pairs that would be due within this many samples are refreshed at a visit too.
LOOK_AHEAD = 8

#: A due pair whose bounding spheres are farther apart than its margin plus this [m] is
#: advanced by the spheres' distance; nearer ones by coal's exact distance.
SPHERE_EXACT_M = 0.05

_ARM_INDEX: weakref.WeakKeyDictionary[CollisionWorld, tuple[np.ndarray, np.ndarray]] = (
    weakref.WeakKeyDictionary()
)
_SPHERES: weakref.WeakKeyDictionary[CollisionWorld, Spheres] = weakref.WeakKeyDictionary()


def pair_joints(world: CollisionWorld) -> tuple[np.ndarray, np.ndarray]:
    """Per collision pair, the lower and the higher arm-joint index of the links its two
    bodies are carried by (-1: a static body or the base)."""
    cached = _ARM_INDEX.get(world)
    if cached is not None:
        return cached
    model = world.kin.model
    arm = {model.getJointId(n): i for i, n in enumerate(world.kin.joint_names)}

    def arm_index(joint: int) -> int:
        while joint != 0 and joint not in arm:
            joint = int(model.parents[joint])
        return arm.get(joint, -1)

    per_geom = np.array([arm_index(int(o.parentJoint)) for o in world.geometry.geometryObjects])
    a, b = per_geom[world.pair_first], per_geom[world.pair_second]
    out = (np.minimum(a, b), np.maximum(a, b))
    _ARM_INDEX[world] = out
    return out


class Spheres(NamedTuple):
    """Per geometry, a sphere that contains it: its local bounding box's centre and
    half-diagonal; where each static one is, and which geometries move."""

    #: Centres in homogeneous coordinates of the parent joint's frame, (k, 4).
    local: np.ndarray
    #: The parent joint of each geometry, (k,).
    joint: np.ndarray
    #: Radii [m], (k,).
    radius: np.ndarray
    #: Whether the geometry moves with a joint, (k,).
    moving: np.ndarray
    #: World centres of the static geometries (zeros for the moving ones), (k, 3).
    static: np.ndarray


def bounding_spheres(world: CollisionWorld) -> Spheres:
    """The bounding spheres of every geometry of ``world`` (cached per world)."""
    cached = _SPHERES.get(world)
    if cached is not None:
        return cached
    local, joint, radius, moving, static = [], [], [], [], []
    for obj in world.geometry.geometryObjects:
        geo = obj.geometry
        geo.computeLocalAABB()
        lo, hi = np.asarray(geo.aabb_local.min_), np.asarray(geo.aabb_local.max_)
        # The placement maps the geometry's frame into its parent joint's (the world's
        # for a static geometry).
        c = obj.placement.act((lo + hi) / 2)
        local.append([*c, 1.0])
        joint.append(int(obj.parentJoint))
        radius.append(float(np.linalg.norm(hi - lo)) / 2)
        moving.append(obj.parentJoint != 0)
        static.append(np.zeros(3) if moving[-1] else c)
    out = Spheres(
        np.array(local), np.array(joint), np.array(radius), np.array(moving), np.array(static)
    )
    _SPHERES[world] = out
    return out


def approach_speeds(world: CollisionWorld, travel: np.ndarray) -> np.ndarray:
    """Per pair, a bound [m per unit line parameter] of how fast its two bodies can
    approach each other on a line whose joints move points by at most ``travel``
    (:func:`process_models.collision.joint_travel`)."""
    lo, hi = pair_joints(world)
    cum = np.concatenate([[0.0], np.cumsum(travel)])  # cum[j + 1] = sum_{i <= j}
    return np.asarray(cum[hi + 1] - cum[lo + 1], dtype=float)


def scan_segment(
    world: CollisionWorld,
    data: CollisionData,
    gd: pin.GeometryData,
    margins_m: np.ndarray,
    mask: np.ndarray,
    fingers: np.ndarray,
    qa: np.ndarray,
    qb: np.ndarray,
    n: int,
    travel: np.ndarray,
    start: int = 0,
) -> int | None:
    """The first sample ``i >= start`` of the ``n``-interval grid on ``qa -> qb`` at which
    an active pair of ``mask`` collides within its margin in ``gd`` (``margins_m``: every
    pair's margin there); None if none does.

    Same result as checking every sample with ``pin.computeCollisions`` (module docstring);
    ``travel`` is the per-joint travel bound of the line.
    """
    model, md, geom = world.kin.model, data.model_data, world.geometry
    active = np.flatnonzero(mask)
    if len(active) == 0:
        return None
    margins = margins_m[active]
    speed = approach_speeds(world, travel)[active]
    free_until = np.full(len(active), -1.0)  # pair proven free for s < free_until
    # Bounding spheres: the static centres are known, the moving ones (only those the
    # active pairs use) are placed at every visit.
    spheres = bounding_spheres(world)
    first, second = world.pair_first[active], world.pair_second[active]
    reach = spheres.radius[first] + spheres.radius[second] + margins + TOLERANCE_M
    used = np.unique(np.concatenate([first, second]))
    moving = used[spheres.moving[used]]
    # Placed by their parent joints (fewer than the geometries).
    joints, row = np.unique(spheres.joint[moving], return_inverse=True)
    joint_list = joints.tolist()
    local = spheres.local[moving]
    centre = spheres.static.copy()
    # Plain lists: the exact loop below indexes them one pair at a time.
    pair_list, margin_list, speed_list = active.tolist(), margins.tolist(), speed.tolist()
    full = world.kin.full_configuration(qa, fingers)
    arm = world.kin.arm_q
    delta = qb - qa
    oMi = md.oMi
    i = start
    while i <= n:
        s = i / n
        full[arm] = qa + delta * s
        pin.forwardKinematics(model, md, full)
        if joint_list:
            h = np.array([oMi[j].homogeneous for j in joint_list])
            centre[moving] = np.einsum("kij,kj->ki", h[row, :3, :], local)
        # Refresh every pair due within the look-ahead, so that visits are spaced.
        due = np.flatnonzero(free_until < s + LOOK_AHEAD / n)
        bound = np.linalg.norm(centre[first[due]] - centre[second[due]], axis=1) - reach[due]
        far = bound > SPHERE_EXACT_M
        with np.errstate(divide="ignore"):
            free_until[due[far]] = s + bound[far] / speed[due[far]]
        near = due[~far]
        if len(near):  # the spheres need only the joints; coal needs the placements
            pin.updateGeometryPlacements(model, md, geom, gd)
        for r in near.tolist():
            k = pair_list[r]
            slack = pin.computeDistance(geom, gd, k).min_distance - margin_list[r] - TOLERANCE_M
            if slack > 0.0:
                v = speed_list[r]
                free_until[r] = s + slack / v if v > 0.0 else math.inf
            elif pin.computeCollision(geom, gd, k):
                return i
            else:
                free_until[r] = s  # free here, checked again at the next sample
        nxt = float(np.min(free_until))
        i = max(i + 1, math.ceil(nxt * n - 1e-9)) if math.isfinite(nxt) else n + 1
    return None
