from __future__ import annotations

import numpy as np
import pytest

from learning.evaluation import evaluate_strategy
from learning.model import CellModel
from learning.solver import solve
from tests.conftest import make_product
from tests.oracle import bfs_closure


def test_one_part_by_hand():
    # each cycle TL 1 holds part 1 with probability 1/2: geometric, mean 2 cycles
    assert solve(make_product(1, []), 1).optimal_mean_cycles == pytest.approx(2.0)


def test_two_free_parts_by_hand(free2):
    # first useful part w.p. 2/3 (1.5 cycles), then the other w.p. 1/3 (3 cycles)
    assert solve(free2, 1).optimal_mean_cycles == pytest.approx(4.5)


def test_chain_by_hand(chain3):
    # one TL: each needed part arrives w.p. 1/4 -> 4 cycles per part
    assert solve(chain3, 1).optimal_mean_cycles == pytest.approx(12.0)


def test_second_tl_helps_by_hand():
    # one part, two TLs: at the start either TL may hold it (P = 3/4 -> 1 cycle);
    # otherwise TL2 then holds the old (empty) TL1 and each new TL1 part is 1/2.
    # E = 3/4 * 1 + 1/4 * (1 + 2) = 1.5
    assert solve(make_product(1, []), 2).optimal_mean_cycles == pytest.approx(1.5)


def test_more_tls_never_hurt(module):
    values = [solve(module, c).optimal_mean_cycles for c in (1, 2, 3)]
    assert values[0] >= values[1] >= values[2]


def test_optimal_policy_attains_its_value_by_simulation(module):
    sol = solve(module, 3)
    m = CellModel(module, 3)
    table = bfs_closure(m, lambda s: sol.action(m.mask_of(s), s[8:]))
    ev = evaluate_strategy(module, 3, table, episodes=20_000, seed=3)
    assert ev.success == 1.0
    assert abs(ev.mean_cycles - sol.optimal_mean_cycles) <= ev.mean_cycles_ci95


def test_policy_is_permitted_everywhere(module):
    sol = solve(module, 2)
    m = CellModel(module, 2)
    rng = np.random.default_rng(1)
    for mi, mask in enumerate(sol.masks[:-1]):
        for b in rng.integers(0, 81, size=20):
            belt = (int(b) % 9, int(b) // 9)
            s = m.make_state(int(mask), belt)
            assert m.forbidden_reason(s, sol.action(int(mask), belt)) is None, (mi, belt)


def test_too_large_a_state_space_is_refused(module, monkeypatch):
    import learning.solver as S
    from sbc.kernel.errors import ConfigError

    monkeypatch.setattr(S, "MAX_SOLVER_STATES", 1000)
    with pytest.raises(ConfigError, match="1,296 states"):
        solve(module, 2)
    assert S.optimum_if_feasible(module, 2) is None
    assert S.optimum_if_feasible(module, 1) == pytest.approx(58.875)


@pytest.mark.parametrize("rules", [[], ["2 after 1", "3 after 1", "4 after all"], ["2 after 1"]])
@pytest.mark.parametrize("tls", [1, 2, 3])
def test_vectorised_and_compiled_solvers_agree(rules, tls):
    from learning.solver import _solve_numpy
    from learning.solver_kernel import solve_compiled
    from sbc.kernel.mdp import state_space

    product = make_product(4, rules)
    space = state_space(product, tls)
    v1, p1 = _solve_numpy(space, 1e-13, 100_000)
    prereq = np.array(product.prerequisite_masks, dtype=np.int64)
    v2, p2 = solve_compiled(space.masks, space.masks, prereq, 4, tls, 1e-13, 100_000)
    assert np.allclose(v1, v2, rtol=0, atol=1e-9)
    # where the two pick different actions (ties), both strategies attain the optimum
    from learning.exact import evaluate_actions

    for policy in (p1, p2):
        ev = evaluate_actions(space, policy.ravel())
        assert ev.always_succeeds and abs(ev.mean_cycles - v1[0].mean()) < 1e-8


@pytest.mark.parametrize(
    ("family", "n", "tls"), [("module", 12, 2), ("chain", 9, 3), ("loose", 7, 2)]
)
def test_compiled_solver_agrees_on_slowly_converging_masks(family, n, tls):
    """Long chains: within a mask one part in n + 1 is mountable, so the wait values
    converge slowly and the compiled solver's extrapolation steps are taken."""
    from learning.families import make_family
    from learning.solver import _solve_numpy
    from learning.solver_kernel import solve_compiled
    from sbc.kernel.mdp import state_space

    product = make_family(family, n)
    space = state_space(product, tls)
    v1, _ = _solve_numpy(space, 1e-13, 100_000)
    prereq = np.array(product.prerequisite_masks, dtype=np.int64)
    v2, p2 = solve_compiled(space.masks, space.masks, prereq, n, tls, 1e-13, 100_000)
    assert np.allclose(v1, v2, rtol=1e-12, atol=1e-9)
    from learning.exact import evaluate_actions

    ev = evaluate_actions(space, p2.ravel())
    assert ev.always_succeeds and ev.mean_cycles == pytest.approx(v1[0].mean(), rel=1e-10)


@pytest.mark.slow
def test_module_16_parts_4_tls_policy_attains_the_value():
    """The issue's case (2,672,672 states): the solver's strategy, evaluated exactly by
    the independent policy evaluation, attains the solver's optimum."""
    from learning.exact import evaluate_actions
    from learning.families import make_family
    from sbc.kernel.mdp import state_space

    product = make_family("module", 16)
    sol = solve(product, 4)
    assert sol.values.size == 2_672_672
    ev = evaluate_actions(state_space(product, 4), sol.policy.ravel())
    assert ev.always_succeeds
    assert ev.mean_cycles == pytest.approx(sol.optimal_mean_cycles, rel=1e-10)
