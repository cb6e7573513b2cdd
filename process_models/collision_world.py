"""The data of the collision world (:mod:`process_models.collision`): the resolution
constants, the movable contents of the cell (:class:`Scene`), the contacts a grasp or
place move is for (:class:`Allowance`), a found :class:`Contact`, the constant model
(:class:`CollisionWorld`) and its workspace (:class:`CollisionData`). The module
docstring of :mod:`process_models.collision` explains them; every name here is
importable from there as well.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from process_models.kinematics import Kinematics

#: Largest travel [m] of any body point between two checked samples of a transit move.
STEP_M = 0.01
#: ... of a grasp or place move (they pass the belt and the stack within millimetres:
#: the Panda's finger tips end 4.5 mm above the surface at the default grasp height).
CONTACT_STEP_M = 0.004
#: A start within this distance [rad] per joint of a checked configuration counts as it
#: (PyBullet settles every segment end to 1e-4 rad).
SNAP_TOL_RAD = 1e-4
#: How far [m] the executed path may leave the commanded one, allowed for in the margin
#: of every transit pair against the cell: a physics backend's robot follows its
#: trajectory only as closely as its motors do (PyBullet's TCP: at most 0.55 mm off the
#: commanded path and 0.65 mm from the commanded point on the acceptance runs of
#: ``benchmarks/bench_tracking.py``), so the executed clearance keeps ``clearance_m``.
TRACKING_M = 0.001

Slot = tuple  # ("tl", k, part) | ("mount", part)
#: A collision pair's group key: ``"self"``, ``("cell", key)``, a slot or
#: ``("held", part, other)`` (see :attr:`CollisionWorld.pair_group`).
PairGroup = str | tuple[Any, ...]


@dataclass(frozen=True)
class Scene:
    """The movable contents of the cell.

    Attributes:
        belt: Part on each TL 1..c (0 = empty).
        mounted: Parts mounted at the station.
        held: The part in the gripper (0 = none).
        crowd: Further TL slots ``("tl", k, part)`` counted as occupied: several parts
            on one TL at once, the *envelope* a detour is planned in (every part any TL
            may hold; :meth:`process_models.planning.PlanningContext.envelope`).
    """

    belt: tuple[int, ...]
    mounted: frozenset[int] = frozenset()
    held: int = 0
    crowd: frozenset[Slot] = frozenset()

    def slots(self) -> tuple[Slot, ...]:
        """The occupied slots, in a fixed order."""
        tl = tuple(("tl", k, p) for k, p in enumerate(self.belt, start=1) if p > 0)
        if self.crowd:
            tl = tuple(sorted(set(tl) | self.crowd))
        return tl + tuple(("mount", p) for p in sorted(self.mounted))

    def without_tl(self, tl: int) -> Scene:
        """This scene with none of :attr:`crowd`'s parts on TL ``tl``."""
        if not self.crowd:
            return self
        crowd = frozenset(s for s in self.crowd if s[1] != tl)
        return Scene(self.belt, self.mounted, self.held, crowd)


@dataclass(frozen=True)
class Allowance:
    """Contacts a grasp or place move is for.

    Attributes:
        gripper: Slots the gripper may touch (the part it is about to grasp or has just
            released).
        held: Bodies the held part may touch: ``"belt"``, ``"station"`` or slots (the
            support it is lifted from or set down on).
        fingers: Slots only the fingers may touch (the narrower form of ``gripper`` the
            measuring instrument uses: the ``grasp`` rule of
            :data:`sbc.kernel.contacts.ALLOWED_CONTACTS`).
    """

    gripper: frozenset[Slot] = frozenset()
    held: frozenset[object] = frozenset()
    fingers: frozenset[Slot] = frozenset()


NO_ALLOWANCE = Allowance()


@dataclass(frozen=True)
class Contact:
    """A collision found on a checked motion.

    Attributes:
        first: Name of one body (a robot link or ``part P (held)``).
        second: Name of the other body.
        fraction: Where on the motion, 0 (start) .. 1 (end).
    """

    first: str
    second: str
    fraction: float

    def __str__(self) -> str:
        return f"{self.first} - {self.second}"


@dataclass(frozen=True, eq=False)
class CollisionWorld:
    """The constant collision model of one cell (see :mod:`process_models.collision`).

    Build with :func:`~process_models.collision_build.build_world`.

    Attributes:
        kin: The robot's kinematics (its ``model`` drives the geometry placements).
        geometry: Robot geometries followed by the cell's bodies and slots.
        names: Body name of each geometry (links by their URDF link name).
        pair_first: First geometry of each collision pair.
        pair_second: Second geometry of each collision pair.
        pair_group: Group key of each pair: ``"self"``, ``"cell"`` or a slot; held-part
            pairs are ``("held", part, other)`` with ``other`` one of those.
        pair_kind: Per pair, ``"self"`` (both bodies move) or ``"cell"``.
        pair_gripper: Per pair, whether its robot body moves with the gripper.
        group_index: Pair indices per group: ``"self"``, ``"cell"``, each slot, each
            slot without the gripper's pairs (``("arm", slot)``) or the fingers'
            (``("nofinger", slot)``), and per held part ``("held", part, other)``.
        pair_scene_group: Per pair, the group a query restricted by ``groups`` counts it
            in (``"self"``, ``"cell"`` or a slot).
        corners: Bounding-box corners (local) of every moving geometry, (k, 8, 3).
        corner_geometry: The geometry index of each row of ``corners``.
        subtree_of_arm: Per arm joint, which rows of ``corners`` it moves.
        held_geometry: Part -> geometry index of the held part.
        cell_keys: Keys of the static bodies (``"table"``, ..., ``("obstacle", name)``).
        radii: ``R_j`` per arm joint (see :mod:`process_models.collision`).
        clearance_m: The layout's clearance.
        snap_slack_m: How far a start snapped by :data:`SNAP_TOL_RAD` moves any point.
        finger_open: Finger positions while nothing is held.
        finger_closed: Per part, finger positions while holding it.
        source: The layout, for messages.
    """

    kin: Kinematics = field(repr=False)
    geometry: pin.GeometryModel = field(repr=False)
    names: tuple[str, ...]
    pair_first: np.ndarray
    pair_second: np.ndarray
    pair_group: tuple[object, ...]
    pair_kind: tuple[str, ...]
    pair_gripper: np.ndarray
    radii: np.ndarray
    clearance_m: float
    snap_slack_m: float
    group_index: dict[object, np.ndarray] = field(repr=False)
    pair_scene_group: tuple[object, ...] = field(repr=False)
    corners: np.ndarray = field(repr=False)
    corner_geometry: np.ndarray = field(repr=False)
    subtree_of_arm: np.ndarray = field(repr=False)
    held_geometry: dict[int, int] = field(repr=False)
    cell_keys: tuple[object, ...]
    finger_open: np.ndarray
    finger_closed: dict[int, np.ndarray]
    source: str

    @property
    def n_pairs(self) -> int:
        """Number of collision pairs in the model."""
        return len(self.pair_group)

    def path_length_bound(self, qa: np.ndarray, qb: np.ndarray) -> float:
        """Upper bound [m] of how far any body point travels on the line ``qa -> qb``."""
        return float(np.dot(self.radii, np.abs(np.asarray(qb) - np.asarray(qa))))

    def samples(self, qa: np.ndarray, qb: np.ndarray, step: float) -> int:
        """Intervals the line ``qa -> qb`` is split into for a travel <= ``step`` by the
        configuration-independent bound (see :func:`line_samples` for the tight one)."""
        return max(1, math.ceil(self.path_length_bound(qa, qb) / step - 1e-12))


@dataclass(eq=False)
class CollisionData:
    """Workspace of :class:`CollisionWorld` queries: pinocchio data, one geometry data
    per margin set (``transit``, ``contact``) and one for placements only (``scratch``).
    Create with :func:`create_data`."""

    model_data: pin.Data
    transit: pin.GeometryData
    contact: pin.GeometryData
    scratch: pin.GeometryData
    active_key: dict[str, object] = field(default_factory=dict)
    #: Security margin of every pair in ``transit`` and in ``contact`` (what create_data
    #: set them to, kept as arrays for the segment check).
    margins: dict[str, np.ndarray] = field(default_factory=dict)
