"""Property-based tests (hypothesis) of the model's invariants over random products and c."""

from __future__ import annotations

import json
from collections import Counter

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from control_models import build_control_model, load_control_model, save_control_model
from control_models.io import to_json_dict
from learning.counting import count_states, feasible_masks
from learning.model import CellModel
from learning.solver import solve
from sbc.kernel.errors import ControlModelError
from sbc.kernel.product import Product
from tests.conftest import make_product
from tests.learning.test_counting import brute_force


@st.composite
def products(draw, max_parts: int = 5) -> Product:
    """A random acyclic product: every rule points from a higher to a lower number."""
    n = draw(st.integers(1, max_parts))
    pairs = draw(
        st.lists(
            st.tuples(st.integers(2, max(2, n)), st.integers(1, max(1, n - 1))).filter(
                lambda p: p[0] > p[1] and p[0] <= n
            ),
            max_size=6,
        )
    )
    return make_product(n, [f"{a} after {b}" for a, b in pairs])


@st.composite
def states(draw, product: Product, tls: int) -> tuple[int, ...]:
    model = CellModel(product, tls)
    mask = draw(st.sampled_from(feasible_masks(product)))
    belt = draw(st.lists(st.integers(0, product.n_parts), min_size=tls, max_size=tls))
    return model.make_state(mask, belt)


@settings(max_examples=150, deadline=None)
@given(data=st.data(), product=products(), tls=st.integers(1, 4))
def test_permitted_action_never_decreases_the_assembly(data, product, tls):
    model = CellModel(product, tls)
    s = data.draw(states(product, tls))
    a = data.draw(st.integers(0, tls))
    new = data.draw(st.integers(0, product.n_parts))
    r = model.step(s, a, new)
    if r.forbidden:
        assert r.state == s and a > 0
        return
    before, after = model.mask_of(s), model.mask_of(r.state)
    assert before & after == before  # nothing unmounted
    assert bin(after).count("1") - bin(before).count("1") == (1 if a > 0 else 0)
    assert after in feasible_masks(product)  # the rules hold afterwards


@settings(max_examples=150, deadline=None)
@given(data=st.data(), product=products(), tls=st.integers(1, 4))
def test_belt_conserves_parts_except_the_leaving_one(data, product, tls):
    model = CellModel(product, tls)
    n = product.n_parts
    s = data.draw(states(product, tls))
    a = data.draw(st.integers(0, tls))
    new = data.draw(st.integers(0, n))
    r = model.step(s, a, new)
    if r.forbidden:
        return
    belt = list(s[n:])
    if a > 0:
        mounted = belt[a - 1]
        belt[a - 1] = 0
        assert r.state[mounted - 1] == mounted
    expect = Counter(belt[:-1] + [new])
    assert Counter(r.state[n:]) == expect
    assert r.state[n] == new and tuple(r.state[n + 1 :]) == tuple(belt[:-1])  # order kept


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(product=products(max_parts=4), tls=st.integers(1, 2))
def test_state_count_equals_brute_force(product, tls):
    assert count_states(product, tls) == brute_force(product, tls)


def _optimal_cm(product: Product, tls: int, seed: int):
    sol = solve(product, tls)
    model = CellModel(product, tls)
    n = product.n_parts
    return build_control_model(
        product, tls, lambda s: sol.action(model.mask_of(s), s[n:]), seed=seed
    )


@settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(product=products(max_parts=4), tls=st.integers(1, 3), seed=st.integers(0, 2**31))
def test_control_model_round_trips(tmp_path_factory, product, tls, seed):
    cm = _optimal_cm(product, tls, seed)
    path = tmp_path_factory.mktemp("rt") / "cm.json"
    save_control_model(cm, path)
    again = load_control_model(path)
    assert again.strategy == cm.strategy
    assert again.sequence == cm.sequence
    assert to_json_dict(again) == to_json_dict(cm)


@pytest.fixture(scope="module")
def cm_bytes(tmp_path_factory) -> bytes:
    cm = _optimal_cm(make_product(3, ["2 after 1"]), 2, 1)
    path = tmp_path_factory.mktemp("corrupt") / "cm.json"
    save_control_model(cm, path)
    return path.read_bytes()


@settings(
    max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.data())
def test_byte_corruption_is_refused_clearly(tmp_path_factory, cm_bytes, data):
    raw = bytearray(cm_bytes)
    for _ in range(data.draw(st.integers(1, 4))):
        i = data.draw(st.integers(0, len(raw) - 1))
        raw[i] = data.draw(st.integers(0, 255))
    path = tmp_path_factory.mktemp("c") / "cm.json"
    path.write_bytes(bytes(raw))
    try:
        cm = load_control_model(path)
    except ControlModelError as exc:
        msg = str(exc)
        assert str(path) in msg and "\n" not in msg
        return
    # A corruption that still yields a valid file (e.g. a changed part name) passed every
    # check of the loader (coverage, permitted actions, trace, sequence): what it loaded
    # is a usable control model.
    model = cm.model
    for s, a in cm.strategy.items():
        assert model.forbidden_reason(s, a) is None
    assert cm.sequence[-1].kind == "stop"
    json.loads(bytes(raw))


def test_random_strategy_tables_agree_with_kernel_evaluation():
    """The kernel's table evaluation matches a Python rollout of the same table."""
    from control_models.model import rollout
    from learning.evaluation import evaluate_strategy

    product = make_product(3, ["3 after all"])
    cm = _optimal_cm(product, 2, 5)
    ev = evaluate_strategy(product, 2, cm.strategy, episodes=4000, seed=1)
    lengths = [len(rollout(cm.model, cm.action_for, seed)) - 1 for seed in range(4000)]
    assert ev.success == 1.0
    assert ev.mean_cycles == pytest.approx(np.mean(lengths), rel=0.05)
