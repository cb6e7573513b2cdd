"""Planning every move a run can need, before the run (``sbc layout check``).

A run plans each Pick&Place when it comes; :func:`check_moves` plans all of them up front,
with the same planner, the same budget and the same seeds, so a layout that passes does
not fail in the middle of a run:

- **Every transit move of a Pick&Place**: to above each TL from home and from above the
  station of each part (where the previous Place ended), and from above each TL to above
  the station of each part holding it; and back home from above the station of each part
  (the final ``stop``). Each is checked in its envelope, the most crowded cell it can meet
  (:meth:`process_models.detour.DetourPlanner.envelope`): a straight line free there is
  free in every cell, and a colliding one gets the detour the run will take (the run plans
  its detours in the same envelope, seeded by the same query, so it finds the same one).
- **Every grasp and place move**: each part picked from each TL with every other TL holding
  every part at once, and placed with every part mounted that may precede it.

A move that cannot be planned is reported by name, with the planner's one-line error.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from process_models.collision import Scene
from process_models.model import ProcessModel
from sbc.kernel.errors import PlanningError
from sbc.kernel.tasks import Pick, Place


@dataclass(frozen=True)
class MoveReport:
    """One move checked by :func:`check_moves`.

    Attributes:
        name: The move, as ``Pick&Place`` errors name it.
        detour: Waypoints of its detour (0: the straight line is free in its envelope).
        reason: Why it cannot be planned ("" if it can).
    """

    name: str
    detour: int = 0
    reason: str = ""

    @property
    def ok(self) -> bool:
        """Whether the move can be planned."""
        return not self.reason


def _label(end: object) -> str:
    if end == "home":
        return "home"
    assert isinstance(end, tuple)  # ("tl", k) | ("station", p): built by transit_moves
    return f"above TL {end[1]}" if end[0] == "tl" else f"above the station (part {end[1]})"


def transit_moves(pm: ProcessModel) -> list[tuple[str, object, object, int]]:
    """``(task, from, to, held part)`` of every transit move a run of ``pm`` can make
    (module docstring); ``from``/``to`` name taught points as the detour planner does."""
    n, tls = pm.product.n_parts, pm.tls
    out: list[tuple[str, object, object, int]] = []
    for k in range(1, tls + 1):
        for start in ["home", *(("station", q) for q in range(1, n + 1))]:
            out.append((f"pick from TL {k}", start, ("tl", k), 0))
        for p in range(1, n + 1):
            out.append((f"place(part={p}) after pick(tl={k})", ("tl", k), ("station", p), p))
    for q in range(1, n + 1):
        out.append(("stop", ("station", q), "home", 0))
    return out


def check_moves(pm: ProcessModel) -> tuple[MoveReport, ...]:
    """Plan every move a run of ``pm`` can need (module docstring); never raises for a
    move that fails: its report says why.

    Raises:
        UnreachablePoseError: if a taught point is out of reach (check the points first).
    """
    ctx = pm.context
    ctx.taught.teach_all()
    named = dict(ctx.endpoints())
    planner = ctx.detours
    iterations = pm.layout.planning_iterations
    out: list[MoveReport] = []
    for task, a, b, held in transit_moves(pm):
        name = f"{task}: move {_label(a)} -> {_label(b)}"
        start, goal = np.asarray(named[a]), np.asarray(named[b])
        env = planner.envelope(start, goal, Scene((0,) * pm.tls, frozenset(), held))
        hit = ctx.checker.line(start, goal, env)
        if hit is None:
            out.append(MoveReport(name))
            continue
        detour = planner.plan(start, goal, env)
        if detour is None:
            reason = (
                f"the direct move hits {hit} and no collision-free detour was found in "
                f"{iterations} RRT-Connect iterations (layout {pm.layout.source})"
            )
            out.append(MoveReport(name, reason=reason))
        else:
            out.append(MoveReport(name, detour=len(detour) - 1))
    n = pm.product.n_parts
    every = frozenset(("tl", k, p) for k in range(1, pm.tls + 1) for p in range(1, n + 1))
    for k in range(1, pm.tls + 1):
        for p in range(1, n + 1):
            belt = tuple(p if j == k else 0 for j in range(1, pm.tls + 1))
            scene = Scene(belt, planner.may_mount.get(p, frozenset()), 0, every)
            name = f"Pick&Place of part {p} from TL {k}: grasp and place moves"
            try:
                pm.plan_tasks([Pick(k, p), Place(p)], pm.home_configuration_rad, scene)
            except PlanningError as exc:
                out.append(MoveReport(name, reason=str(exc)))
            else:
                out.append(MoveReport(name))
    return tuple(out)
