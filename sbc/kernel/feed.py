"""The seeded part feed of the belt, shared by every backend and by rollouts.

The order in which parts enter the cell is random (paper, Section 2). One generator
seeded from one seed draws the initial belt and then one new part per cycle, each
uniform in 0..n (0 = no part), so the same seed gives the same parts on every backend.
"""

from __future__ import annotations

import numpy as np

from sbc.kernel.errors import ConfigError

#: Seeds are non-negative 64-bit signed integers (what every layer, OPC UA included,
#: can carry).
MAX_SEED = 2**63 - 1


def check_seed(seed: object, where: str = "seed") -> int:
    """The seed as an int.

    Raises:
        ConfigError: naming ``where`` unless ``seed`` is an integer in 0..2^63-1.
    """
    if (
        isinstance(seed, bool)
        or not isinstance(seed, int | np.integer)
        or not 0 <= seed <= MAX_SEED
    ):
        raise ConfigError(f"{where}: expected an integer 0..{MAX_SEED}, got {seed!r}")
    return int(seed)


class PartFeed:
    """Draws parts for the belt from ``numpy.random.default_rng(seed)``.

    Args:
        n_parts: Number of parts n of the product.
        tls: Number of transfer locations c.
        seed: The run's seed.
    """

    def __init__(self, n_parts: int, tls: int, seed: int) -> None:
        self.n_parts = n_parts
        self.tls = tls
        self._rng = np.random.default_rng(check_seed(seed))

    def initial(self) -> tuple[int, ...]:
        """The belt at the episode start: every TL independently uniform in 0..n."""
        return tuple(int(x) for x in self._rng.integers(0, self.n_parts + 1, size=self.tls))

    def next_part(self) -> int:
        """The part that arrives on TL 1 after a belt shift (0 = none)."""
        return int(self._rng.integers(0, self.n_parts + 1))


def shift_belt(tl_parts: tuple[int, ...], new_part: int) -> tuple[int, ...]:
    """The belt after one cycle: ``tl_c <- tl_{c-1} ... tl_2 <- tl_1``, ``tl_1 <- new_part``."""
    return (new_part, *tl_parts[:-1])
