from __future__ import annotations

from itertools import product as cartesian

import pytest

from learning.counting import count_agent_states, count_states, feasible_masks
from learning.model import CellModel
from tests.conftest import make_product


@pytest.mark.parametrize(
    ("tls", "rules", "expected"), [(1, True, 144), (3, True, 11664), (1, False, 2296)]
)
def test_paper_counts(module, tls, rules, expected):
    assert count_states(module, tls, rules) == expected


def test_module_feasible_assembly_states(module):
    assert len(feasible_masks(module)) == 16
    assert count_agent_states(module) == 144


def test_hand_checked_chain(chain3):
    # {}, {1}, {1,2}, {1,2,3}: 4 assembly states, 4 belt values per TL
    assert feasible_masks(chain3) == (0b000, 0b001, 0b011, 0b111)
    assert count_states(chain3, 1) == 16
    assert count_states(chain3, 2) == 64
    # without rules: (2^3 - 1) * 4 + 1
    assert count_states(chain3, 1, rules=False) == 29


def brute_force(product, tls: int) -> int:
    """Every state vector that a run from any start state can reach."""
    m = CellModel(product, tls)
    seen = set()
    frontier = [m.make_state(0, b) for b in cartesian(range(product.n_parts + 1), repeat=tls)]
    seen.update(frontier)
    while frontier:
        nxt = []
        for s in frontier:
            if m.is_target(s):
                continue
            for a in range(tls + 1):
                if m.forbidden_reason(s, a) is None:
                    for new in range(product.n_parts + 1):
                        s2 = m.step(s, a, new).state
                        if s2 not in seen:
                            seen.add(s2)
                            nxt.append(s2)
        frontier = nxt
    return len(seen)


@pytest.mark.parametrize(
    "rules",
    [[], ["2 after 1"], ["1 first", "4 after all"], ["2 after 1", "3 after 1", "4 after 2"]],
)
@pytest.mark.parametrize("tls", [1, 2])
def test_counts_equal_brute_force_enumeration(rules, tls):
    product = make_product(4, rules)
    assert count_states(product, tls) == brute_force(product, tls)
