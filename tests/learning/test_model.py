"""T and R (Listings 1 and 2) step by step, and every forbidden case of rules 1-6."""

from __future__ import annotations

import numpy as np
import pytest

from learning import kernel as K
from learning.model import FORBIDDEN_REWARD, CellModel, reward


def sv(mounted: list[int], tls: list[int], n: int = 8) -> tuple[int, ...]:
    return tuple(p if p in mounted else 0 for p in range(1, n + 1)) + tuple(tls)


def test_listing1_one_tl(module):
    m = CellModel(module, 1)
    s = sv([], [1])
    r = m.step(s, 1, new_part=2)  # mount part 1 (lines 4-7), new part 2 (line 8)
    assert r.state == sv([1], [2]) and reward(r) == 0 and not r.terminated
    r = m.step(r.state, 0, new_part=0)  # None: only the new part changes
    assert r.state == sv([1], [0])


def test_listing2_three_tls_shift_register(module):
    m = CellModel(module, 3)
    s = sv([1], [2, 6, 3])
    r = m.step(s, 2, new_part=7)  # mount 6 from TL2, TL2 empties, then shift
    assert r.state == sv([1, 6], [7, 2, 0])
    r = m.step(r.state, 0, new_part=4)  # None: TL3 (0) leaves, TL1 <- 4
    assert r.state == sv([1, 6], [4, 7, 2])
    r = m.step(r.state, 3, new_part=0)  # mount 2 from TL3
    assert r.state == sv([1, 2, 6], [0, 4, 7])


def test_completion_reward_and_termination(module):
    m = CellModel(module, 1)
    r = m.step(sv([1, 2, 3, 4, 5, 6, 7], [8]), 1, new_part=3)
    assert reward(r) == 1.0 and r.terminated and r.completed and not r.forbidden
    assert m.is_target(r.state)


@pytest.mark.parametrize(
    ("mounted", "tls", "action", "rule"),
    [
        ([], [2, 1, 1], 1, "rules 1-4"),  # rule 1: base plate first
        ([1, 2, 3], [4, 0, 0], 1, "rules 1-4"),  # rule 2: pins after cover
        ([1, 2], [7, 0, 0], 1, "rules 1-4"),  # rule 3: cover after enclosed part 3
        ([1, 2, 3, 7, 4, 5], [8, 0, 0], 1, "rules 1-4"),  # rule 4: glass cover last (6 missing)
        ([1, 6], [0, 6, 0], 2, "rule 5"),  # rule 5: part already mounted
        ([1], [0, 2, 2], 1, "rule 6"),  # rule 6: empty TL
        ([1, 2, 3, 7], [5, 4, 5], 2, None),  # pins 4 and 5 differ: 4 is fine
    ],
)
def test_forbidden_actions(module, mounted, tls, action, rule):
    m = CellModel(module, 3)
    s = sv(mounted, tls)
    reason = m.forbidden_reason(s, action)
    r = m.step(s, action, new_part=1)
    if rule is None:
        assert reason is None and not r.forbidden
        return
    assert rule in reason
    assert r.forbidden and r.terminated and reward(r) == FORBIDDEN_REWARD and r.state == s


def test_none_is_always_permitted(module):
    m = CellModel(module, 3)
    rng = np.random.default_rng(0)
    for _ in range(50):
        s = m.start_state(rng)
        assert m.permitted_actions(s)[0]


@pytest.mark.parametrize(("product_name", "c"), [("module", 1), ("module", 2), ("chain3", 3)])
def test_kernel_step_matches_the_mdp_exhaustively(request, product_name, c):
    """The compiled env_step and packed_step agree with sbc.kernel.mdp on every state, action
    and new part of small cells."""
    from itertools import product as cartesian

    from sbc.kernel.mdp import feasible_masks

    prod = request.getfixturevalue(product_name)
    n = prod.n_parts
    m = CellModel(prod, c)
    prereq = np.array(prod.prerequisite_masks, dtype=np.int64)
    bits = int(n).bit_length()
    belt_mask = (1 << (c * bits)) - 1
    for mask in feasible_masks(prod)[:-1]:
        for belt in cartesian(range(n + 1), repeat=c):
            s = m.make_state(mask, belt)
            packed = sum(p << (k * bits) for k, p in enumerate(belt))
            for a in range(c + 1):
                for new in range(n + 1):
                    ref = m.step(s, a, new)
                    tls = np.array(belt, dtype=np.int64)
                    mask2, r, status = K.env_step(mask, tls, a, new, prereq, prod.full_mask)
                    pmask, pbelt, pstatus = K.packed_step(
                        mask, packed, a, new, prereq, prod.full_mask, bits, belt_mask
                    )
                    assert status == pstatus == (2 if ref.forbidden else int(ref.completed))
                    if ref.forbidden:
                        continue
                    assert r == reward(ref)
                    assert m.make_state(int(mask2), tls) == ref.state
                    unpacked = [(int(pbelt) >> (k * bits)) & ((1 << bits) - 1) for k in range(c)]
                    assert m.make_state(int(pmask), unpacked) == ref.state


def test_kernel_rng_is_uniform_and_reproducible():
    rng = np.array([42], dtype=np.uint64)
    draws = [K.rand_int(rng, 9) for _ in range(90_000)]
    counts = np.bincount(draws, minlength=9)
    assert counts.min() > 9000 and counts.max() < 11000
    rng2 = np.array([42], dtype=np.uint64)
    assert [K.rand_int(rng2, 9) for _ in range(100)] == draws[:100]
