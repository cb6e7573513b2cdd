"""Product families: reproducible, valid, and with the state counts their docs claim."""

from __future__ import annotations

from itertools import product as cartesian

import pytest

from learning.counting import count_agent_states, count_states, feasible_masks
from learning.families import FAMILIES, MIN_PARTS, feasible_count, make_family
from learning.model import CellModel
from sbc.kernel.errors import ConfigError
from sbc.kernel.product import default_product


def reachable_states(product, tls: int) -> set[tuple[int, ...]]:
    """Every state vector reachable from any start state by permitted actions (BFS)."""
    model = CellModel(product, tls)
    n = product.n_parts
    start = [model.make_state(0, belt) for belt in cartesian(range(n + 1), repeat=tls)]
    seen = set(start)
    frontier = list(start)
    while frontier:
        nxt = []
        for s in frontier:
            if model.is_target(s):
                continue  # the episode ends here
            for a in range(tls + 1):
                if model.forbidden_reason(s, a) is not None:
                    continue
                for new in range(n + 1):
                    s2 = model.step(s, a, new).state
                    if s2 not in seen:
                        seen.add(s2)
                        nxt.append(s2)
        frontier = nxt
    return seen


def reachable_masks(product) -> set[int]:
    """Assembly states of a BFS over mount orders (independent of learning.counting)."""
    n = product.n_parts
    seen = {0}
    frontier = [0]
    while frontier:
        nxt = []
        for mask in frontier:
            for p in range(1, n + 1):
                m2 = mask | (1 << (p - 1))
                if product.can_mount(p, mask) and m2 not in seen:
                    seen.add(m2)
                    nxt.append(m2)
        frontier = nxt
    return seen


CASES = [(name, n, 1) for name in FAMILIES for n in range(MIN_PARTS, 9)] + [
    (name, n, 2) for name in FAMILIES for n in range(MIN_PARTS, 6)
]


@pytest.mark.parametrize(("name", "n", "tls"), CASES)
def test_state_counts_match_a_search_of_the_reachable_states(name, n, tls):
    product = make_family(name, n)
    states = reachable_states(product, tls)
    f = feasible_count(name, n)
    assert len(states) == f * (n + 1) ** tls == count_states(product, tls)
    assert len({CellModel(product, tls).mask_of(s) for s in states}) == f


@pytest.mark.parametrize("name", list(FAMILIES))
def test_closed_form_feasible_counts_up_to_16_parts(name):
    for n in range(MIN_PARTS, 17):
        product = make_family(name, n)
        masks = reachable_masks(product)
        assert len(masks) == feasible_count(name, n) == len(feasible_masks(product))
        assert count_agent_states(product) == len(masks) * (n + 1)


def test_module_family_at_8_parts_is_the_papers_module():
    module = make_family("module", 8)
    default = default_product()
    assert module.precedence == default.precedence
    assert module.prerequisite_masks == default.prerequisite_masks
    assert module.rules == default.rules
    assert len(feasible_masks(module)) == 16
    assert count_states(module, 1) == 144
    assert count_states(module, 3) == 11664


@pytest.mark.parametrize("n", [6, 9, 12, 16])
def test_module_family_grows_the_chain_only(n):
    product = make_family("module", n)
    assert feasible_count("module", n) == 2 * n
    names = [p.name for p in product.parts]
    assert names[0] == "base plate" and names[-1] == "lid" and names[-2] == "cover"
    assert names.count("pin A") == names.count("pin B") == names.count("free part") == 1
    assert sum(x.startswith("chain part") for x in names) == n - 6


@pytest.mark.parametrize("name", list(FAMILIES))
def test_families_are_pure_functions_of_n(name):
    for n in (3, 7, 16):
        a, b = make_family(name, n), make_family(name, n)
        assert a == b
        assert a.prerequisite_masks == b.prerequisite_masks
        assert a.n_parts == n


@pytest.mark.parametrize("name", ["module", "loose"])
def test_base_first_and_lid_last(name):
    for n in range(MIN_PARTS, 17):
        pre = make_family(name, n).prerequisite_masks
        full = (1 << n) - 1
        assert pre[0] == 0  # the base needs nothing
        assert pre[n - 1] == full & ~(1 << (n - 1))  # the lid needs everything else
        assert all(m & 1 for m in pre[1:])  # everything needs the base


def test_chain_family_is_a_strict_sequence():
    pre = make_family("chain", 5).prerequisite_masks
    assert pre == (0b0, 0b1, 0b11, 0b111, 0b1111)


@pytest.mark.parametrize(
    ("name", "n"), [("gearbox", 8), ("module", 2), ("chain", 25), ("loose", 8.0)]
)
def test_bad_family_or_size_is_a_config_error(name, n):
    with pytest.raises(ConfigError):
        make_family(name, n)
