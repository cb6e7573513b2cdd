"""The collision world: pairs, known colliding and free configurations, held parts, the
resolution guarantee, obstacles, detours and planning errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from process_models import ProcessModel
from process_models.collision import (
    CONTACT_STEP_M,
    STEP_M,
    Allowance,
    Scene,
    check_configuration,
    check_line,
    create_data,
    line_samples,
    min_distance,
    query,
)
from process_models.contract import final_configuration
from process_models.meter import MotionMeter
from sbc.kernel.contracts import CellObservation, GripperCommand, is_contact_move
from sbc.kernel.errors import PlanningError
from sbc.kernel.product import load_product
from sbc.kernel.tasks import Pick, Place

EXAMPLES = Path(__file__).parents[2] / "examples" / "obstacles"


@pytest.fixture(scope="module")
def pm_wall(product) -> ProcessModel:
    return ProcessModel.create(product, 3, "panda", EXAMPLES / "wall.toml")


def _empty(pm: ProcessModel) -> Scene:
    return Scene((0,) * pm.tls)


def test_robot_geometry_and_srdf_pairs(pm_panda: ProcessModel, pm_ur5: ProcessModel):
    for pm, geoms, pairs in ((pm_panda, 17, 44), (pm_ur5, 18, 99)):
        world = pm.context.world
        assert len(pm.robot.kinematics.geometry.geometryObjects) == geoms
        assert len(world.group_index["self"]) == pairs + 0  # held-part pairs are per part


def test_known_free_and_colliding_configurations(pm_panda: ProcessModel):
    pm = pm_panda
    world, data = pm.context.world, create_data(pm.context.world)
    q = query(world, _empty(pm))
    assert check_configuration(world, data, pm.home_configuration_rad, q) is None
    # Shoulder pitched far forward: the hand goes through the table.
    down = pm.home_configuration_rad.copy()
    down[1] = 1.7
    hit = check_configuration(world, data, down, query(world, _empty(pm), groups=["cell"]))
    assert hit is not None and "table" in (hit.first, hit.second)
    # A self-collision: the forearm folded onto the upper arm, wrist into the base.
    rng = np.random.default_rng(0)
    found = None
    for _ in range(400):
        cfg = rng.uniform(pm.robot.lower_rad, pm.robot.upper_rad)
        qs = query(world, _empty(pm), groups=["self"])
        hit = check_configuration(world, data, cfg, qs)
        if hit is not None:
            found = hit
            break
    assert found is not None
    links = {
        pin_name for pin_name in world.names[: len(pm.robot.kinematics.geometry.geometryObjects)]
    }
    assert found.first in links and found.second in links


def test_held_part_moves_with_the_gripper_and_its_contacts(pm_panda: ProcessModel):
    pm = pm_panda
    world, data = pm.context.world, create_data(pm.context.world)
    at = pm.context.taught.tl_at(1, 6)
    holding = Scene((0,) * pm.tls, frozenset(), 6)
    # At the grasp pose the held part stands on the belt: a contact on a transit move ...
    hit = check_configuration(world, data, at, query(world, holding))
    assert hit is not None and {hit.first, hit.second} == {"part 6 (held)", "belt"}
    # ... the very contact a pick's ascent is allowed to start with.
    up = query(world, holding, contact=True, allowance=Allowance(held=frozenset({"belt"})))
    assert check_configuration(world, data, at, up) is None
    # The part comes along: lifted above the TL it is clear, and it is never checked
    # against the fingers that hold it.
    above = pm.context.taught.tl_above(1)
    assert check_configuration(world, data, above, query(world, holding)) is None
    d, _ = min_distance(world, data, above, query(world, holding))
    assert 0.09 < d < 0.2
    # A part on the neighbouring TL is in the way of a held part swung low over it.
    crowded = Scene((0, 6, 0), frozenset(), 6)
    low = pm.context.taught.tl_at(2, 6)
    hit = check_configuration(world, data, low, query(world, crowded))
    assert hit is not None and "part 6 on TL 2" in (hit.first, hit.second)


def _points(world, data, q: np.ndarray, held: int, fingers: np.ndarray) -> np.ndarray:
    """World positions of every moving body's bounding-box corners (the held part's too)."""
    kin = world.kin
    gd = pin.GeometryData(world.geometry)
    full = kin.full_configuration(q, fingers)
    pin.updateGeometryPlacements(kin.model, data.model_data, world.geometry, gd, full)
    others = set(world.held_geometry.values()) - {world.held_geometry.get(held, -1)}
    out = []
    for i, obj in enumerate(world.geometry.geometryObjects):
        if obj.parentJoint == 0 or i in others:
            continue
        geo = obj.geometry
        geo.computeLocalAABB()
        lo, hi = np.asarray(geo.aabb_local.min_), np.asarray(geo.aabb_local.max_)
        corners = np.array(
            [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
        )
        m = gd.oMg[i]
        out.append(corners @ m.rotation.T + m.translation)
    return np.concatenate(out)


@pytest.mark.parametrize("pm_name", ["pm_panda", "pm_ur5"])
def test_resolution_bounds_the_travel_between_checked_samples(pm_name, request):
    """Between two checked samples of a line no point of any moving body (held part
    included) travels more than the step: measured on finely subdivided intervals."""
    pm = request.getfixturevalue(pm_name)
    world, data = pm.context.world, create_data(pm.context.world)
    rng = np.random.default_rng(1)
    for trial in range(6):
        held = (0, 6, 1)[trial % 3]
        q = query(world, Scene((0,) * pm.tls, frozenset(), held))
        qa = rng.uniform(pm.robot.lower_rad, pm.robot.upper_rad)
        qb = np.clip(
            qa + rng.uniform(-1.0, 1.0, pm.robot.dof), pm.robot.lower_rad, pm.robot.upper_rad
        )
        for step in (STEP_M, CONTACT_STEP_M):
            n = line_samples(world, data, qa, qb, q, step)
            assert n <= world.samples(qa, qb, step)  # never looser than the static bound
            for i in rng.choice(n, size=min(n, 3), replace=False):
                fine = [qa + (qb - qa) * (i + f) / n for f in np.linspace(0.0, 1.0, 17)]
                pts = np.array([_points(world, data, c, held, q.fingers) for c in fine])
                travel = np.linalg.norm(np.diff(pts, axis=0), axis=2).sum(axis=0)
                assert travel.max() <= step + 1e-9


def test_a_free_line_keeps_the_clearance_between_its_samples(pm_panda: ProcessModel):
    pm = pm_panda
    world, data = pm.context.world, create_data(pm.context.world)
    scene = Scene((1, 0, 6), frozenset({1}), 2)
    q = query(world, scene)
    qa, qb = pm.context.taught.tl_above(1), pm.context.taught.station_above(2)
    assert check_line(world, data, qa, qb, q) is None
    dists = [min_distance(world, data, qa + (qb - qa) * s, q)[0] for s in np.linspace(0, 1, 400)]
    assert min(dists) >= world.clearance_m


def test_wall_the_direct_move_would_hit_is_planned_around(pm_wall: ProcessModel):
    pm = pm_wall
    ctx = pm.context
    scene = Scene((2, 0, 0), frozenset({1}), 2)
    above_tl, above_station = ctx.taught.tl_above(1), ctx.taught.station_above(2)
    hit = ctx.checker.line(above_tl, above_station, scene)
    assert hit is not None and "obstacle 'wall'" in (hit.first, hit.second)
    state = (1, 0, 0, 0, 0, 0, 0, 0, 2, 0, 0)
    plan = pm.plan_action(1, state, pm.home_configuration_rad)
    meter = MotionMeter(ctx.world, ctx.layout, ctx.taught.home_rad)
    held = 0
    belt = (2, 0, 0)
    for step in plan.steps:
        if isinstance(step, GripperCommand):
            held, belt = (2, (0, 0, 0)) if step.close else (0, belt)
            continue
        obs = CellObservation(belt, (1,) if held or not step.contact_move else (1, 2), held)
        report = meter(step, obs)
        assert report.contacts == ()
        if not is_contact_move(step):
            assert report.min_clearance_m >= ctx.layout.clearance_m
    assert np.allclose(final_configuration(plan, pm.home_configuration_rad), above_station)


def test_obstacle_over_a_tl_fails_before_anything_moves(product):
    with pytest.raises(PlanningError) as err:
        ProcessModel.create(product, 3, "panda", EXAMPLES / "blocked_tl.toml")
    msg = str(err.value)
    assert "TL 2" in msg and "obstacle 'bracket'" in msg and "\n" not in msg


def fortress(tmp_path: Path) -> Path:
    """The wall layout with a wall far higher than the robot reaches, and a budget of 50
    RRT-Connect iterations: TL 1 is cut off from home."""
    text = (EXAMPLES / "wall.toml").read_text()
    text = text.replace("size_m = [0.40, 0.02, 0.25]", "size_m = [0.40, 0.02, 2.5]")
    text = text.replace("center_xyz_m = [0.55, 0.10, 0.125]", "center_xyz_m = [0.55, 0.10, 1.25]")
    text = text.replace("clearance_m = 0.005", "clearance_m = 0.005\nplanning_iterations = 50")
    path = tmp_path / "fortress.toml"
    path.write_text(text)
    return path


def test_no_detour_in_the_budget_is_a_planning_error(product, tmp_path: Path):
    # A wall far higher than the robot reaches, and a small iteration budget: the search
    # gives up on its own seeded samples, whatever the clock.
    path = fortress(tmp_path)
    pm = ProcessModel.create(product, 3, "panda", path)
    with pytest.raises(PlanningError) as err:
        pm.plan_action(1, (0,) * 8 + (1, 0, 0), pm.home_configuration_rad)
    msg = str(err.value)
    assert "obstacle 'wall'" in msg and "detour" in msg and "\n" not in msg
    assert "50 RRT-Connect iterations" in msg
    assert msg.startswith("move(tl:1): the direct move hits ")  # home -> TL 1 is cut off


def test_a_seconds_budget_is_deprecated_and_ignored(product, tmp_path: Path):
    text = (EXAMPLES / "wall.toml").read_text()
    path = tmp_path / "old.toml"
    path.write_text(
        text.replace("clearance_m = 0.005", "clearance_m = 0.005\nplanning_budget_s = 0.01")
    )
    with pytest.warns(FutureWarning, match="planning_budget_s is deprecated and ignored"):
        old = ProcessModel.create(product, 3, "panda", path)
    new = ProcessModel.create(product, 3, "panda", EXAMPLES / "wall.toml")
    state = (1, 0, 0, 0, 0, 0, 0, 0, 2, 0, 0)
    a = old.plan_action(1, state, old.home_configuration_rad)
    b = new.plan_action(1, state, new.home_configuration_rad)
    assert len(a.steps) == len(b.steps)  # the 10 ms budget changed nothing
    for x, y in zip(a.steps, b.steps, strict=True):
        assert type(x) is type(y)
        if not isinstance(x, GripperCommand):
            assert np.array_equal(x.sample(x.duration_s)[0], y.sample(y.duration_s)[0])


GEARBOX = Path(__file__).parents[2] / "examples" / "gearbox"


@pytest.mark.parametrize("robot,example", [("panda", None), ("ur5", None), ("panda", GEARBOX)])
def test_every_place_in_its_most_crowded_cell(robot, example, product):
    """Each part can be picked and placed with every other part that may precede it
    already mounted and the belt full (the layouts' sibling gaps and grasp heights)."""
    if example is None:
        pm = ProcessModel.create(product, 3, robot)
    else:
        gearbox = load_product(example / "product.toml")[0]
        pm = ProcessModel.create(gearbox, 2, robot, example / "layout.toml")
    prod, n = pm.product, pm.product.n_parts
    for p in range(1, n + 1):
        after = {
            q for q in range(1, n + 1) if q != p and prod.prerequisite_masks[q - 1] >> (p - 1) & 1
        }
        mounted = frozenset(q for q in range(1, n + 1) if q != p and q not in after)
        scene = Scene((p,) + (n,) * (pm.tls - 1), mounted, 0)
        plan = pm.plan_tasks([Pick(1, p), Place(p)], pm.home_configuration_rad, scene)
        assert plan.tasks == (Pick(1, p), Place(p))


@pytest.mark.slow  # plans the run's 83 moves, the failing ones to their budget: minutes
def test_layout_check_fails_naming_the_move_that_cannot_be_planned(tmp_path: Path, capsys):
    """Every taught point of the fortress is reachable and clear, but the wall cuts off
    TL 1 from home: the check plans the run's moves, so it fails (exit 3) naming one."""
    from sbc.cli import main

    path = fortress(tmp_path)
    assert main(["--json", "layout", "check", str(path), "--tls", "3"]) == 3
    import json

    printed = capsys.readouterr().out
    out = json.loads(
        printed[printed.index("\n{") + 1 :] if not printed.startswith("{") else printed
    )
    assert out["unreachable"] == 0 and out["colliding"] == 0  # the points are fine
    assert out["moves_failing"] >= 1 and out["ok"] is False
    problem = out["first_problem"]
    assert "move" in problem and "obstacle 'wall'" in problem and "50 RRT-Connect" in problem
