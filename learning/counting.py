"""Counting the states of the environment, with and without the assembly rules.

With rules, an assembly state is a set of mounted parts closed under the precedence
relation (an order ideal); there are F of them, including the empty and the complete
assembly, and each combines with any of the (n + 1)^c belt allocations:

    states_with_rules = F * (n + 1)^c          (module: 16 * 9 = 144, 16 * 9^3 = 11664)

Without rules every subset of the n parts is an assembly state. The paper's formula
2^n (n + 1) - n for one TL counts the complete assembly once, whatever the TL holds
(its target state "X"). Generalised to c TLs:

    states_without_rules = (2^n - 1) * (n + 1)^c + 1   (module, c = 1: 2296)

The two counts follow the paper's two conventions (with rules it keeps the target's
belt variants, without rules it merges them), so that both reproduce its figures.
One agent of the multi-agent learner sees ``[a_1 .. a_n, tl_i]``: F * (n + 1) states.
"""

from __future__ import annotations

from sbc.kernel.mdp import count_feasible, feasible_masks, state_count
from sbc.kernel.product import Product

__all__ = ["count_agent_states", "count_feasible", "count_states", "feasible_masks"]


def count_states(product: Product, tls: int, rules: bool = True) -> int:
    """Number of environment states for ``tls`` transfer locations (see module doc)."""
    if rules:
        return state_count(product, tls)
    n = product.n_parts
    return (2**n - 1) * (n + 1) ** tls + 1


def count_agent_states(product: Product, rules: bool = True) -> int:
    """States one agent of the multi-agent learner can see (one TL), whatever c is."""
    return count_states(product, 1, rules)


def deferral_agent_states(product: Product, tls: int, near: bool = True) -> list[int]:
    """States each of c deferral agents can see (``[a, tl_i, U_i, W_i, N_i]``; ``near``
    False: without ``N_i``, on a belt that moves several TLs per Pick&Place), from
    :func:`learning.deferral.per_agent_states`."""
    from learning.deferral import per_agent_states
    from sbc.kernel.mdp import feasible_masks

    masks = list(feasible_masks(product))
    return [per_agent_states(masks, product.n_parts, i, tls, near) for i in range(1, tls + 1)]
