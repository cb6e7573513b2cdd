"""The management component of the multi-agent learner (Section 4, Figures 6 and 7).

It sits between c identical agents and the environment:

1. **decompose** each environment state ``[a_1..a_n, tl_1..tl_c]`` into the agents'
   reduced states ``[a_1..a_n, tl_i]``;
2. **select** one of the agents' actions: Pick&Place (1) wins over None (0); among
   several Pick&Place proposals the highest agent index wins (TL c leaves the cell
   next, TL 1 and 2 are still reachable in later cycles);
3. **translate** agent i's Pick&Place into environment action i (None stays 0);
4. **route** the reward only to the selected agent; the others get an empty reward
   (``None``) and do not learn this step.

When no agent proposes Pick&Place, None is forwarded. Our reading (DESIGN.md): *every*
agent learns from that step, each from its own reduced next state with reward 0,
because every agent's own action (None) was the one carried out.

The compiled kernel (:func:`learning.kernel.train_multi`) applies exactly these rules
inline for speed; ``tests/learning/test_management.py`` checks the two agree.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass


@dataclass(frozen=True)
class Selection:
    """The management's decision for one step.

    Attributes:
        env_action: Action sent to the environment (0 = None, i = Pick&Place on TL i).
        agent: 1-based index of the selected agent, or 0 when None was forwarded.
    """

    env_action: int
    agent: int


class Management:
    """Coordinates ``agents`` identical agents over ``n_parts`` parts.

    Args:
        n_parts: Parts n of the product.
        agents: Number of agents c (= transfer locations).
    """

    def __init__(self, n_parts: int, agents: int) -> None:
        self.n_parts = n_parts
        self.agents = agents

    def decompose(self, state: Sequence[int]) -> list[tuple[int, ...]]:
        """Reduced state ``[a_1..a_n, tl_i]`` of every agent i = 1..c (Figure 7)."""
        n = self.n_parts
        head = tuple(int(x) for x in state[:n])
        return [head + (int(state[n + i]),) for i in range(self.agents)]

    def select(self, actions: Sequence[int]) -> Selection:
        """Pick&Place over None; the highest proposing agent wins; translate its action."""
        for i in range(self.agents - 1, -1, -1):
            if actions[i] == 1:
                return Selection(env_action=i + 1, agent=i + 1)
        return Selection(env_action=0, agent=0)

    def route_reward(self, selection: Selection, reward: float) -> list[float | None]:
        """Reward per agent: the selected agent gets ``reward``, the others ``None``
        (empty: no learning). When None was forwarded every agent gets ``reward``."""
        if selection.agent == 0:
            return [reward] * self.agents
        return [reward if i + 1 == selection.agent else None for i in range(self.agents)]
