"""Seeding in one place: every random draw of a run derives from one documented seed.

``numpy.random.SeedSequence(seed)`` spawns independent child streams by purpose, so
that, e.g., adding evaluation episodes never changes the training draws:

- ``TRAIN``: the learning kernel's SplitMix64 state (exploration, ties, belt feed);
- ``EVAL``: the kernel state for evaluation episodes (seeded by ``eval_seed``).
"""

from __future__ import annotations

import numpy as np

TRAIN, EVAL = 0, 1


def kernel_rng(seed: int, purpose: int) -> np.ndarray:
    """A fresh kernel generator state (one ``uint64`` in an array) for ``purpose``."""
    child = np.random.SeedSequence(seed).spawn(purpose + 1)[purpose]
    return child.generate_state(1, dtype=np.uint64)
