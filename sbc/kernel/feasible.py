"""The feasible assembly states of a product: every set of mounted parts the rules can
reach, as bit masks (:func:`feasible_masks`), and how many there are
(:func:`count_feasible`, without enumerating them). Both views of the cell MDP in
:mod:`sbc.kernel.mdp` are built on them; ``from sbc.kernel.mdp import X`` works for
every public name here.
"""

from __future__ import annotations

from functools import lru_cache

from sbc.kernel.errors import ConfigError
from sbc.kernel.product import Product

#: Most feasible assembly states the enumeration takes on (the dense state space and
#: the solver need them one by one); beyond it, counts come from the components alone.
MAX_FEASIBLE = 1 << 21


def _components(product: Product) -> list[list[int]]:
    """Parts (0-based) in groups that no rule connects (connected components)."""
    n = product.n_parts
    parent = list(range(n))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for later, earlier in product.precedence:
        parent[root(later - 1)] = root(earlier - 1)
    groups: dict[int, list[int]] = {}
    for i in range(n):
        groups.setdefault(root(i), []).append(i)
    return list(groups.values())


def _ideals(product: Product, parts: list[int], limit: int) -> list[int] | None:
    """Every feasible mask over ``parts`` (closed under the rules), or None beyond ``limit``."""
    pre = product.prerequisite_masks
    members = 0
    for p in parts:
        members |= 1 << p
    seen = {0}
    frontier = [0]
    while frontier:
        nxt = []
        for mask in frontier:
            for p in parts:
                bit = 1 << p
                if not mask & bit and (mask & pre[p] & members) == (pre[p] & members):
                    m2 = mask | bit
                    if m2 not in seen:
                        seen.add(m2)
                        nxt.append(m2)
                        if len(seen) > limit:
                            return None
        frontier = nxt
    return sorted(seen)


def count_feasible(product: Product) -> int:
    """F, the number of feasible assembly states (empty and complete included), without
    enumerating them all: the product of the counts of the rule-connected components
    (a part that no rule names counts 2: mounted or not).

    Raises:
        ConfigError: if one component alone has more than :data:`MAX_FEASIBLE` states.
    """
    total = 1
    for group in _components(product):
        if len(group) == 1:
            total *= 2
            continue
        ideals = _ideals(product, group, MAX_FEASIBLE)
        if ideals is None:
            raise ConfigError(
                f"product {product.name!r}: a group of {len(group)} parts linked by rules has "
                f"more than {MAX_FEASIBLE:,} feasible assembly states; too many to count"
            )
        total *= len(ideals)
    return total


@lru_cache(maxsize=64)
def feasible_masks(product: Product) -> tuple[int, ...]:
    """Every assembly state reachable under the rules, as sorted bit masks.

    Raises:
        ConfigError: if there are more than :data:`MAX_FEASIBLE` (checked first, by
            :func:`count_feasible`).
    """
    f = count_feasible(product)
    if f > MAX_FEASIBLE:
        raise ConfigError(
            f"product {product.name!r}: {f:,} feasible assembly states, more than the "
            f"{MAX_FEASIBLE:,} SBC enumerates; add rules or use fewer parts"
        )
    masks = _ideals(product, list(range(product.n_parts)), MAX_FEASIBLE)
    return tuple(masks or ())
