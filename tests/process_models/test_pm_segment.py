"""The fast segment check (conservative advancement with a bounding-sphere broad phase)
and the planner's yes/no line check (end and middle sample first) give the answer of
checking every sample, on free and colliding lines, transit and
grasp/place margins, in a crowded cell with obstacles."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from process_models import ProcessModel
from process_models.collision import (
    Scene,
    create_data,
    line_free,
    query,
    scan_line,
    scan_line_every_sample,
)

EXAMPLES = Path(__file__).parents[2] / "examples" / "obstacles"


@pytest.fixture(scope="module")
def pm_window(product) -> ProcessModel:
    return ProcessModel.create(product, 3, "panda", EXAMPLES / "window.toml")


def test_fast_scan_agrees_with_every_sample(pm_window: ProcessModel):
    pm = pm_window
    world, data = pm.context.world, create_data(pm.context.world)
    taught = pm.context.taught
    ends = [taught.home_rad, *(taught.tl_above(k) for k in (1, 2, 3))]
    ends += [taught.station_above(p) for p in (1, 4, 8)]
    crowd = frozenset(("tl", k, p) for k in (1, 2, 3) for p in range(1, 9))
    rng = np.random.default_rng(7)
    outcomes = {"free": 0, "hit": 0}
    for trial in range(24):
        held = (0, 6, 1)[trial % 3]
        scene = Scene((0, 0, 0), frozenset({1, 2}), held, crowd)
        contact = trial % 4 == 3
        q = query(world, scene, contact)
        qa = ends[rng.integers(len(ends))]
        if trial % 2:
            qb = ends[rng.integers(len(ends))]
        else:  # a random nearby configuration: often in collision
            step = rng.uniform(-0.6, 0.6, pm.robot.dof)
            qb = np.clip(qa + step, pm.robot.lower_rad, pm.robot.upper_rad)
        fast = scan_line(world, data, qa, qb, q)
        full = scan_line_every_sample(world, data, qa, qb, q)
        assert fast == full, (trial, fast, full)
        assert line_free(world, data, qa, qb, q) == (full is None), trial
        outcomes["free" if full is None else "hit"] += 1
    # Both kinds of answer were compared (otherwise the agreement says little).
    assert outcomes["free"] >= 3 and outcomes["hit"] >= 3, outcomes
