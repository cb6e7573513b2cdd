"""Mapping between cell observations and the state vector ``SV = [a_1..a_n, tl_1..tl_c]``.

``a_p`` is ``p`` when part p is mounted, else 0; ``tl_k`` is the part on TL k, 0 when
empty (see :mod:`sbc.kernel.mdp`). After an action the part arriving on TL 1 is not known in
advance; expected states and observations mark it with :data:`sbc.kernel.mdp.UNKNOWN_PART`.
"""

from __future__ import annotations

import operator
from collections.abc import Sequence
from typing import SupportsIndex

from process_models.guard import check_action
from sbc.kernel.contracts import CellObservation
from sbc.kernel.errors import CellError
from sbc.kernel.mdp import UNKNOWN_PART, next_state, split_state
from sbc.kernel.product import Product


def state_vector(product: Product, tls: int, obs: CellObservation) -> tuple[int, ...]:
    """The state vector of an observation.

    Raises:
        CellError: for a belt of the wrong length or part numbers out of range.
    """
    n = product.n_parts
    belt = tuple(_part_number(p) for p in obs.tl_parts)
    if len(belt) != tls:
        raise CellError(f"observation: expected {tls} transfer locations, got {len(belt)}")
    checked: list[int] = []
    for k, part in enumerate(belt, start=1):
        if part is None or not 0 <= part <= n:
            raise CellError(
                f"observation: TL {k} holds {obs.tl_parts[k - 1]!r}; expected a part 0..{n}"
            )
        checked.append(part)
    assembly = [0] * n
    for raw in obs.mounted_parts:
        part = _part_number(raw)
        if part is None or not 1 <= part <= n:
            raise CellError(f"observation: mounted part {raw!r} not in 1..{n}")
        assembly[part - 1] = part
    return (*assembly, *checked)


def _part_number(value: object) -> int | None:
    """An integer part number, accepting any integer type a backend reports (numpy's
    too, via ``__index__``); None for anything else (floats, strings, bools)."""
    if isinstance(value, bool) or not isinstance(value, SupportsIndex):
        return None
    try:
        return operator.index(value)
    except TypeError:  # an __index__ that refuses
        return None


def observation_from_state(product: Product, tls: int, state: Sequence[int]) -> CellObservation:
    """The observation a state vector describes (``UNKNOWN_PART`` allowed on TL 1)."""
    values = tuple(int(v) for v in state)
    n = product.n_parts
    checked = (*values[:n], *(0 if v == UNKNOWN_PART else v for v in values[n:]))
    mask, _ = split_state(product, tls, checked)
    mounted = tuple(p for p in range(1, product.n_parts + 1) if mask & (1 << (p - 1)))
    return CellObservation(tl_parts=values[n:], mounted_parts=mounted)


def expected_state(
    product: Product, tls: int, state: Sequence[int], action: int
) -> tuple[int, ...]:
    """The state after a permitted ``action``: part mounted, TL emptied, belt shifted.

    TL 1 holds :data:`UNKNOWN_PART`.

    Raises:
        ForbiddenTaskError: if the rules forbid ``action`` in ``state``.
    """
    check_action(product, tls, action, state)
    return next_state(product, tls, state, action, UNKNOWN_PART)


__all__ = [
    "UNKNOWN_PART",
    "expected_state",
    "observation_from_state",
    "state_vector",
]
