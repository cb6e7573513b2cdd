"""A hand-written baseline strategy: no learning, just the rules.

Useful as a reference (how far is a learned strategy from "always mount something")
and as a control model for tests and benchmarks of the layers below the CM.
"""

from __future__ import annotations

from collections.abc import Sequence

from sbc.product import Product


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
