"""The line against queueing theory: blocking that blocks, losses that are counted, and
the M/M/1/K and M/D/1/K closed forms within their confidence intervals."""

from __future__ import annotations

import numpy as np
import pytest

from line_models import LineConfig, LineError, report
from line_models.config import Arrivals, parse_line
from line_models.queueing import line_places, mg1k, mm1k
from line_models.sim import Line
from line_models.validation import CASES, QueueCase, simulate
from sbc.kernel.textfile import parse_toml
from tests.line_models.test_line import PRODUCT, greedy, timing


@pytest.mark.parametrize("rate", [0.2, 0.5, 0.9, 1.3])
@pytest.mark.parametrize("places", [1, 2, 5, 9])
def test_the_embedded_chain_gives_the_mm1k_closed_form(rate, places):
    a, b = mg1k(rate, places, "exponential", 1.0), mm1k(rate, places, 1.0)
    assert np.allclose(a.probabilities, b.probabilities, atol=1e-10)
    assert a.throughput_per_s == pytest.approx(b.throughput_per_s, rel=1e-10)


def test_one_place_is_insensitive_to_the_service_law():
    # M/G/1/1: p_1 = rho / (1 + rho) whatever the law of the service time
    for service in ("deterministic", "exponential"):
        q = mg1k(0.7, 1, service, 1.5)
        assert q.full_probability == pytest.approx(1.05 / 2.05, rel=1e-12)


def test_a_blocked_upstream_is_one_more_place():
    assert line_places(0, "block") == 2 and line_places(3, "block") == 5
    assert line_places(3, "lose") == 4


@pytest.mark.parametrize(
    "case",
    [
        # the long one (6 s) in CI only; the quick run keeps the other
        pytest.param(c, marks=pytest.mark.slow) if c.name.startswith("M/M/1") else c
        for c in CASES
        if c.name in ("M/M/1, B = 0, block", "M/D/1, B = 2, lose")
    ],
    ids=lambda c: c.name,
)
def test_the_line_is_the_queue_theory_says(case: QueueCase):
    theory = case.theory()
    sim = simulate(case, 1.0, range(1, 9))
    expected = {
        "throughput_per_s": theory.throughput_per_s,
        "full": theory.full_probability,
        "buffer": theory.mean_buffer_level(case.capacity),
    }
    for key, value in expected.items():
        # two half-widths of the 95 % interval: a fixed-seed test, not a coin toss
        assert abs(sim[key].mean - value) <= max(2 * sim[key].ci95, 1e-9), (key, sim[key], value)


def _poisson_line(capacity, on_full="block", rate=0.6, hours=2.0, record=False):
    cfg = LineConfig(arrivals=Arrivals("poisson", (), rate), buffer_capacity=capacity,
                     on_full=on_full)  # fmt: skip
    line = Line(PRODUCT, 3, timing("continuous"), cfg, 3, record=record)
    line.run(greedy(), hours)
    return line, report(line, hours)


def test_production_pauses_while_blocked_no_hidden_backlog():
    line, rep = _poisson_line(0, rate=2.0, record=True)
    assert rep.upstream_blocked_fraction > 0.3
    gaps = np.diff(line.arrival_times)
    # every delivery is followed by a fresh production time: never two at one instant
    # (a precomputed schedule would release its backlog in bursts once unblocked)
    assert gaps.size > 100 and np.all(gaps > 0)
    made = rep.parts_arrived
    assert made <= line.count.advances + 1  # nothing piles up behind a blocked section


def test_capacity_matters():
    _, none = _poisson_line(0)
    _, six = _poisson_line(6)
    assert six.upstream_blocked_fraction < none.upstream_blocked_fraction
    assert six.tl1_empty_fraction < none.tl1_empty_fraction
    assert six.parts_arrived > none.parts_arrived


def test_a_full_buffer_loses_parts_when_asked_and_counts_them():
    line, rep = _poisson_line(2, on_full="lose", rate=2.0)
    assert rep.parts_lost > 0 and rep.upstream_blocked_fraction == 0
    offered = rep.parts_lost + rep.parts_arrived
    assert offered == pytest.approx(2.0 * 7200, rel=0.05)  # Poisson: production never pauses
    assert rep.as_dict()["buffer_on_full"] == "lose"
    assert sum(line.count.lost_by_part) == rep.parts_lost


@pytest.mark.parametrize(
    ("text", "match"),
    [
        (
            '[buffer]\non_full = "drop"\n',
            r"field 'buffer.on_full': expected one of \['block', 'lose'\]",
        ),
        ('[buffer]\ncapacity = 0\non_full = "lose"\n', r"needs a buffer \(capacity >= 1\)"),
    ],
)
def test_on_full_is_checked(text, match):
    with pytest.raises(LineError, match=match):
        parse_line(parse_toml(text, "L.toml", LineError), "L.toml", 3)
