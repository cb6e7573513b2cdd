"""T and R of the paper (Listings 1 and 2) as the learners see them.

T is the kernel's one cell MDP (:mod:`sbc.kernel.mdp`); this module adds what is the learners'
own: the reward of a forbidden action (the paper's -inf, replaced by a finite sentinel
in an explicit terminal update so that no Q-value ever becomes NaN) and the cycle cap
that truncates an episode. The compiled learning kernel (:mod:`learning.kernel`)
implements the same T and R on integer-coded states and is tested state by state
against :class:`sbc.kernel.mdp.CellModel`.
"""

from __future__ import annotations

from sbc.kernel.mdp import DEFAULT_MAX_CYCLES, CellModel, StepResult

__all__ = ["DEFAULT_MAX_CYCLES", "FORBIDDEN_REWARD", "CellModel", "StepResult", "reward"]

#: Reward of a forbidden Pick&Place: the paper's -inf as a finite sentinel.
FORBIDDEN_REWARD = -1.0


def reward(result: StepResult, forbidden_reward: float = FORBIDDEN_REWARD) -> float:
    """R: 1 when the action completed the assembly, ``forbidden_reward`` when it broke a
    rule, else 0 (None always gives 0)."""
    if result.forbidden:
        return forbidden_reward
    return 1.0 if result.completed else 0.0
