"""The environment models T and R of the paper (Listings 1 and 2), in plain Python.

This is the readable reference of the MDP. The compiled learning kernel
(:mod:`learning.kernel`) implements the same rules on integer-coded states and is tested
step by step against this module; the Gymnasium/PettingZoo adapters build on it too.

State vector (DESIGN.md): ``SV = [a_1 .. a_n, tl_1 .. tl_c]`` with ``a_p = p`` when part
p is mounted, else 0, and ``tl_k`` the part on transfer location k (0 = empty).
Actions: 0 = None (wait one cycle), k in 1..c = Pick&Place of the part on TL k.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sbc.feed import shift_belt
from sbc.product import Product, validate_tls

#: Reward of a forbidden Pick&Place in the paper is -inf; the learners use this finite
#: sentinel in an explicit terminal update so that no Q-value ever becomes NaN.
FORBIDDEN_REWARD = -1.0

#: Default cap on cycles per episode (truncation of an episode that never finishes).
DEFAULT_MAX_CYCLES = 1000


@dataclass(frozen=True)
class StepResult:
    """Outcome of one action.

    Attributes:
        state: The next state vector (the unchanged state after a forbidden action).
        reward: 1.0 on completion, 0.0 otherwise, ``FORBIDDEN_REWARD`` if forbidden.
        terminated: True when the assembly is complete or the action was forbidden.
        forbidden: True when the action broke a rule (episode aborted).
    """

    state: tuple[int, ...]
    reward: float
    terminated: bool
    forbidden: bool


class CellModel:
    """T and R for one product on a belt with ``tls`` transfer locations.

    Args:
        product: The product and its precedence rules.
        tls: Number of transfer locations c >= 1.
    """

    def __init__(self, product: Product, tls: int) -> None:
        self.product = product
        self.tls = validate_tls(tls)
        self.n_parts = product.n_parts
        self.n_actions = tls + 1

    # -- encoding ------------------------------------------------------------------
    def mask_of(self, state: Sequence[int]) -> int:
        """Bit mask of the mounted parts of a state vector."""
        return self.product.mask_of(state)

    def make_state(self, mask: int, tl_parts: Sequence[int]) -> tuple[int, ...]:
        """The state vector of an assembly mask and a belt allocation."""
        a = tuple((p + 1) if mask >> p & 1 else 0 for p in range(self.n_parts))
        return a + tuple(int(x) for x in tl_parts)

    def is_target(self, state: Sequence[int]) -> bool:
        """Whether every part is mounted (the TLs may hold anything)."""
        return all(state[p] for p in range(self.n_parts))

    # -- rules -----------------------------------------------------------------------
    def forbidden_reason(self, state: Sequence[int], action: int) -> str | None:
        """Why ``action`` is forbidden in ``state`` (rules 1-6), or None if permitted."""
        if not 0 <= action <= self.tls:
            return f"action {action} is outside 0..{self.tls}"
        if action == 0:
            return None
        part = state[self.n_parts + action - 1]
        if part == 0:
            return f"TL {action} is empty (rule 6)"
        if state[part - 1]:
            return f"part {part} is already mounted (rule 5)"
        if not self.product.can_mount(part, self.mask_of(state)):
            return f"part {part} violates the precedence rules (rules 1-4)"
        return None

    def permitted_actions(self, state: Sequence[int]) -> np.ndarray:
        """Boolean mask over the ``tls + 1`` actions."""
        return np.array(
            [self.forbidden_reason(state, a) is None for a in range(self.n_actions)], dtype=bool
        )

    # -- dynamics ---------------------------------------------------------------------
    def start_state(self, rng: np.random.Generator) -> tuple[int, ...]:
        """Episode start: empty assembly, every TL independently uniform in 0..n."""
        return self.make_state(0, rng.integers(0, self.n_parts + 1, size=self.tls))

    def step(self, state: Sequence[int], action: int, new_part: int) -> StepResult:
        """Apply ``action`` (Listing 2), with ``new_part`` arriving on TL 1 afterwards.

        A forbidden action aborts the episode and leaves the state unchanged; a
        permitted one mounts the part, then the belt shifts (``tl_c`` leaves) and
        ``new_part`` arrives on TL 1, as after None.
        """
        sv = list(state)
        if self.forbidden_reason(state, action) is not None:
            return StepResult(tuple(sv), FORBIDDEN_REWARD, True, True)
        n = self.n_parts
        if action > 0:
            idx = n + action - 1
            part = sv[idx]
            sv[part - 1] = part
            sv[idx] = 0
        sv[n:] = shift_belt(tuple(sv[n:]), int(new_part))
        done = self.is_target(sv)
        return StepResult(tuple(sv), 1.0 if done else 0.0, done, False)

    def sample_step(
        self, state: Sequence[int], action: int, rng: np.random.Generator
    ) -> StepResult:
        """:meth:`step` with the new part drawn uniformly from 0..n."""
        return self.step(state, action, int(rng.integers(0, self.n_parts + 1)))
