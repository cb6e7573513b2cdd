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

When no agent proposes Pick&Place, None is forwarded. Who learns from such a step the
paper leaves open, except for its sentence that "only one agent is active in each
iteration step". The default reading (``none_step="nobody"``): no agent's action was
selected, so every agent gets the empty reward and none learns; together with the
tie-break towards Pick&Place (criterion 1) it reaches the optimum on every seed we tried,
where the other readings (``"all"``: every agent learns, each from its own reduced next
state with reward 0; ``"last"``: agent c; ``"random"``: one agent drawn at random) drift
(README, "Multi-agent learning"; ``benchmarks/bench_multi_agent.py``).

The compiled kernel (:func:`learning.kernel.train_multi`) applies exactly these rules
inline for speed; ``tests/learning/test_management.py`` checks the two agree.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sbc.kernel.errors import ConfigError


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
        none_step: Who learns when None is forwarded (see the module doc).
    """

    def __init__(self, n_parts: int, agents: int, none_step: str = "nobody") -> None:
        if none_step not in ("nobody", "all", "last", "random"):
            raise ConfigError(
                f"none_step: expected 'nobody', 'all', 'last' or 'random', got {none_step!r}"
            )
        self.n_parts = n_parts
        self.agents = agents
        self.none_step = none_step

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

    def route_reward(
        self, selection: Selection, reward: float, rng: np.random.Generator | None = None
    ) -> list[float | None]:
        """Reward per agent: the selected agent gets ``reward``, the others ``None``
        (empty: no learning). When None was forwarded, :attr:`none_step` decides who
        gets ``reward`` (``"random"`` draws the agent from ``rng``)."""
        who = selection.agent
        if who == 0:
            if self.none_step == "all":
                return [reward] * self.agents
            if self.none_step == "last":
                who = self.agents
            elif self.none_step == "random":
                if rng is None:
                    raise ConfigError("none_step 'random': route_reward needs an rng")
                who = int(rng.integers(1, self.agents + 1))
        return [reward if i + 1 == who else None for i in range(self.agents)]
