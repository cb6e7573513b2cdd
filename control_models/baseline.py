"""A hand-written baseline strategy: no learning, just the rules.

Useful as a reference (how far is a learned strategy from "always mount something")
and as a control model for tests and benchmarks of the layers below the CM.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sbc.kernel.mdp import StateSpace
from sbc.kernel.product import Product
from sbc.kernel.timing import CellTiming


class GreedyStrategy:
    """Mount a permitted part whenever one is on the belt, from the highest-index TL first
    (TL c leaves the cell next), else wait.

    It has the control-model interface the runtime needs: ``product``, ``tls`` and
    ``action_for(state)``.
    """

    def __init__(self, product: Product, tls: int) -> None:
        self.product = product
        self.tls = tls

    def action_for(self, state: Sequence[int]) -> int:
        """Action 1..c (Pick&Place on that TL) or 0 (None) for a state vector."""
        n = self.product.n_parts
        mask = self.product.mask_of(state)
        for k in range(self.tls, 0, -1):
            if self.product.can_mount(int(state[n + k - 1]), mask):
                return k
        return 0


def greedy_actions(
    product: Product, space: StateSpace, timing: CellTiming | None = None
) -> np.ndarray:
    """:class:`GreedyStrategy` in every dense state of ``space`` at once (the reference
    every learner is compared with), vectorised: large cells cost nothing.

    With a ``timing`` whose robot cannot make some picks (a part on a continuous belt it
    cannot intercept before the belt's end: ``TaskTimes.reachable``), the rule chooses
    among the picks it can make, as the line and the time-aware model permit them.
    """
    idx = np.arange(space.size)
    masks = space.masks[idx // space.belts]
    tl = space.digits(idx)
    pre = np.array(product.prerequisite_masks, dtype=np.int64)
    ok = None if timing is None or timing.tasks.all_reachable else timing.reachable_table()
    first = (masks == 0).astype(np.int64)
    act = np.zeros(space.size, dtype=np.int64)
    for k in range(space.tls):  # low to high: the highest fitting TL is written last
        part = tl[:, k]
        p0 = np.maximum(part - 1, 0)
        fits = (part > 0) & ((masks >> p0) & 1 == 0) & ((masks & pre[p0]) == pre[p0])
        if ok is not None:
            fits &= ok[first, k + 1, part]  # [first, action, part]
        act[fits] = k + 1
    return act
