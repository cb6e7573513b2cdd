"""Detour planning on obstacle layouts: ours against plain OMPL, and per Pick&Place.

``python benchmarks/bench_planning.py [--seeds N]`` prints, for the wall, beam, pillar and
window layouts of ``examples/obstacles/``:

1. Per detour problem (a transit move whose straight line collides in its envelope):
   problem, planner, success, planning time, TCP path length, joint path length.
   ``ours`` is the process model's detour planner (envelope, via home or OMPL RRT-Connect
   with OMPL's simplification and a greedy pass, the shorter in robot time); ``ompl`` is
   OMPL's RRT-Connect with ``PathSimplifier.simplifyMax`` on the same collision world,
   the same validity checks, the same seed and iteration budget.
2. Per layout, kinematic runs of the greedy strategy on seeds 0..N-1 (default 5): whether
   each assembled, collisions, and the planning time per Pick&Place (median, worst), each
   run with a fresh process model (cold caches).

Times are wall-clock seconds of this machine, and the process's CPU seconds beside them
(on a shared machine the wall clock includes waiting for a core; neither is ever used by
a plan). ``checks`` counts the line checks a detour search made.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np
from ompl import geometric as og

from control_models.baseline import GreedyStrategy
from interfaces import create_interface
from process_models import ProcessModel
from process_models.collision import Scene, check_configuration, line_free, query
from process_models.move_check import transit_moves
from process_models.ompl_planner import query_seed, rrt_connect_problem
from sbc.kernel.product import default_product
from sbc.kernel.runtime import run

LAYOUTS = ("wall", "beam", "pillar", "window")
HERE = Path(__file__).parents[1] / "examples" / "obstacles"


def tcp_length(pm: ProcessModel, start: np.ndarray, lines: list[np.ndarray]) -> float:
    pts, a = [], start
    for b in lines:
        pts += [pm.robot.fk(a + (b - a) * s)[:3, 3] for s in np.linspace(0, 1, 25)]
        a = b
    return float(sum(np.linalg.norm(np.diff(np.array(pts), axis=0), axis=1)))


def joint_length(start: np.ndarray, lines: list[np.ndarray]) -> float:
    pts = np.array([start, *lines])
    return float(sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))


def plain_ompl(pm: ProcessModel, start, goal, scene, checks: list[int]) -> list[np.ndarray] | None:
    """OMPL RRT-Connect + simplifyMax, our checks as validity and motion validator
    (``checks[0]`` counts the line checks)."""
    ctx = pm.context
    world, data = ctx.world, ctx.detours.data
    q = query(world, scene)
    problem = rrt_connect_problem(
        start,
        goal,
        ctx.detours.lower,
        ctx.detours.upper,
        lambda x: check_configuration(world, data, x, q) is None,
        counted(lambda a, b: line_free(world, data, a, b, q), checks),
        query_seed(start, goal, scene.held),
    )
    if not problem.solve(pm.layout.planning_iterations):
        return None
    path = problem.pdef.getSolutionPath()
    og.PathSimplifier(problem.si).simplifyMax(path)
    dof = len(start)
    return [
        np.array([path.getState(i)[j] for j in range(dof)]) for i in range(1, path.getStateCount())
    ]


def problems(pm: ProcessModel, limit: int = 3):
    """The first ``limit`` transit moves whose straight line collides in its envelope."""
    named = dict(pm.context.endpoints())
    out = []
    for task, a, b, held in transit_moves(pm):
        start, goal = np.asarray(named[a]), np.asarray(named[b])
        env = pm.context.detours.envelope(start, goal, Scene((0,) * pm.tls, frozenset(), held))
        if pm.context.checker.line(start, goal, env) is not None:
            out.append((f"{task}: {a}->{b}", start, goal, env))
        if len(out) == limit:
            break
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--problems", type=int, default=2)
    ap.add_argument("--layouts", nargs="*", default=list(LAYOUTS), choices=LAYOUTS)
    ap.add_argument("--no-table", action="store_true", help="skip the per-problem table")
    ap.add_argument("--no-runs", action="store_true", help="skip the per-layout runs")
    args = ap.parse_args()
    product = default_product()
    if not args.no_table:
        detour_table(product, args.layouts, args.problems)
    if not args.no_runs:
        run_table(product, args.layouts, args.seeds)


def counted(fn, counter: list[int]):
    """``fn`` counting its calls in ``counter[0]``."""

    def wrapped(*a, **k):
        counter[0] += 1
        return fn(*a, **k)

    return wrapped


def detour_table(product, layouts, limit: int) -> None:
    """Part 1 of the module docstring."""
    print(
        "| layout | problem | planner | success | time s | CPU s | checks | TCP path m "
        "| joint path rad |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for name in layouts:
        for label, start, goal, env in problems(
            ProcessModel.create(product, 3, "panda", HERE / f"{name}.toml"), limit
        ):
            for planner in ("ours", "ompl"):
                pm = ProcessModel.create(product, 3, "panda", HERE / f"{name}.toml")
                checks = [0]
                t, c = time.perf_counter(), time.process_time()
                if planner == "ours":
                    lines = pm.context.detours.plan(start, goal, env)
                else:
                    lines = plain_ompl(pm, start, goal, env, checks)
                dt, dc = time.perf_counter() - t, time.process_time() - c
                ok = lines is not None
                tcp = f"{tcp_length(pm, start, lines):.3f}" if ok else "-"
                joint = f"{joint_length(start, lines):.3f}" if ok else "-"
                n = pm.context.detours.line_checks if planner == "ours" else checks[0]
                print(
                    f"| {name} | {label} | {planner} | {ok} | {dt:.2f} | {dc:.2f} | {n} | {tcp} "
                    f"| {joint} |"
                )
    print()


def run_table(product, layouts, seeds: int) -> None:
    """Part 2 of the module docstring."""
    print(
        "| layout | seeds assembled | collisions | Pick&Place planning median s | worst s "
        "| CPU median s | CPU worst s |"
    )
    print("|---|---|---|---|---|---|---|")
    for name in layouts:
        times: list[float] = []
        cpu: list[float] = []
        done = collisions = 0
        for seed in range(seeds):
            pm = ProcessModel.create(product, 3, "panda", HERE / f"{name}.toml")
            original = pm.plan_action

            def timed(*a, _o=original, _t=times, _c=cpu, **k):
                t, c = time.perf_counter(), time.process_time()
                plan = _o(*a, **k)
                if a[0] != 0:
                    _t.append(time.perf_counter() - t)
                    _c.append(time.process_time() - c)
                return plan

            pm.plan_action = timed  # type: ignore[method-assign]
            iface = create_interface(
                "kinematic",
                product=product,
                cell=pm.cell_spec(),
                robot=pm.robot_spec(),
                motion=pm.motion_model(),
            )
            with iface:
                result = run(GreedyStrategy(product, 3), pm, iface, seed=seed, max_cycles=400)
                collisions += iface.collision_report().collisions
            done += bool(result.assembled)
        print(
            f"| {name} | {done}/{seeds} | {collisions} | "
            f"{statistics.median(times):.2f} | {max(times):.2f} | "
            f"{statistics.median(cpu):.2f} | {max(cpu):.2f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
