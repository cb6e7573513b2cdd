"""The multi-agent view of the assembly cell as a ``pettingzoo.ParallelEnv`` (Section 4).

Agents ``tl_1 .. tl_c``: agent i observes its reduced state ``[a_1 .. a_n, tl_i]``
(``MultiDiscrete([n + 1] * (n + 1))``) and acts in ``Discrete(2)`` (0 = None,
1 = Pick&Place from its TL). The management component — :class:`learning.management.
Management`, the same code the multi-agent learner is tested against — decomposes the
state, selects one proposal (Pick&Place over None, the highest index wins), translates it
into the environment action and routes the reward. The environment itself is the same
:class:`learning.model.CellModel` as the single-agent view (:mod:`learning.gym_env`).

Rewards: the management gives the reward only to the selected agent; the others get an
*empty* reward, which PettingZoo cannot express (a reward must be a number), so they get
0.0 and ``infos[agent]["learns"] = False``: a learner following the paper skips its
update. When no agent proposes Pick&Place, None is forwarded and, by default
(``none_step="nobody"``, the learners' default reading), no agent learns from the step;
``none_step="all"`` gives every agent ``learns = True`` (see :mod:`learning.management`).

``infos[agent]`` also holds ``action_mask`` (int8 over {None, Pick&Place}: Pick&Place is
masked when the environment would forbid it on that agent's TL — another agent may still
win the selection) and, after a step, ``env_action`` (the action the management sent).
Completion, a forbidden selected action (reward ``forbidden_reward`` for the selected
agent) and the cycle cap end the episode for all agents at once; ``agents`` is then empty.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv
from pettingzoo.utils import parallel_to_aec

from learning.envs import RENDER_MODES, CellEpisode, cell_settings, render
from learning.management import Management
from learning.model import DEFAULT_MAX_CYCLES, FORBIDDEN_REWARD
from sbc.kernel.errors import InputError
from sbc.kernel.product import Product


class AssemblyCellParallelEnv(ParallelEnv[str, np.ndarray, int]):
    """c agents, one per transfer location, coordinated by the management component.

    Args:
        tls: Number of transfer locations c (1..8) = number of agents.
        product: A :class:`~sbc.kernel.product.Product`, a product TOML path, or None for the
            paper's 8-part module (:func:`sbc.kernel.product.default_product`).
        max_cycles: Cycle cap after which a running episode is truncated (read at every
            step, so assigning the attribute later takes effect, as PettingZoo's API
            test does).
        forbidden_reward: Reward of a forbidden action; finite and negative.
        render_mode: None, ``"ansi"`` (text) or ``"rgb_array"`` (uint8 image).

    Raises:
        CellError: for a bad ``tls``.
        ProductError: for an unreadable or invalid product file.
        ConfigError: for any other bad argument.
    """

    metadata: dict[str, Any] = {
        "name": "sbc_assembly_cell_v0",
        "render_modes": list(RENDER_MODES),
        "render_fps": 4,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        tls: int = 1,
        product: Product | str | Path | None = None,
        max_cycles: int = DEFAULT_MAX_CYCLES,
        forbidden_reward: float = FORBIDDEN_REWARD,
        render_mode: str | None = None,
        none_step: str = "nobody",
    ) -> None:
        cell_settings(tls, product, max_cycles, forbidden_reward, render_mode).apply(self)
        n, c = self.model.n_parts, self.model.tls
        self.management = Management(n, c, none_step)
        self.possible_agents = [f"tl_{i}" for i in range(1, c + 1)]
        self.agents: list[str] = []
        # one space object per agent, returned by identity (PettingZoo seeds them)
        self.observation_spaces = {
            a: spaces.MultiDiscrete([n + 1] * (n + 1), dtype=np.int64) for a in self.possible_agents
        }
        self.action_spaces = {a: spaces.Discrete(2) for a in self.possible_agents}
        #: The full state vector's space (for centralised critics, :meth:`state`).
        self.state_space = spaces.MultiDiscrete([n + 1] * (n + c), dtype=np.int64)
        self._episode = CellEpisode(self.model)
        self._np_random: np.random.Generator | None = None
        self._np_random_seed: int | None = None

    # -- spaces and randomness -----------------------------------------------------------
    def observation_space(self, agent: str) -> spaces.MultiDiscrete:
        """Agent's reduced state ``[a_1 .. a_n, tl_i]`` (the same object every call)."""
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Discrete:
        """{0 = None, 1 = Pick&Place from the agent's TL} (the same object every call)."""
        return self.action_spaces[agent]

    @property
    def np_random(self) -> np.random.Generator:
        """The environment's generator (start belt and new parts), as in Gymnasium."""
        if self._np_random is None:
            self._np_random, self._np_random_seed = seeding.np_random()
        return self._np_random

    # -- PettingZoo API ------------------------------------------------------------------
    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """Start an episode with every agent live.

        Args:
            seed: Seeds the generator (start belt and every new part); None keeps the
                current one (a fresh random one on the first reset).
            options: Accepted for API compatibility; unused.
        """
        if seed is not None:
            self._np_random, self._np_random_seed = seeding.np_random(seed)
        state = self._episode.reset(self.np_random)
        self.agents = list(self.possible_agents)
        masks = self._masks()
        return self._observe(state), {a: {"action_mask": masks[a]} for a in self.agents}

    def step(self, actions: dict[str, Any]) -> tuple[
        dict[str, np.ndarray],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:  # fmt: skip
        """Every live agent proposes; the management selects, translates and routes.

        Raises:
            InputError: for a missing, unknown or out-of-space action, or when stepping
                after the episode ended (``agents`` empty) or before :meth:`reset`.
        """
        if not self.agents:
            raise InputError("step(): the episode is over (or never started); call reset() first")
        unknown = sorted(set(actions) - set(self.agents))
        if unknown:
            raise InputError(f"step(): actions for unknown or finished agents {unknown}")
        proposals = []
        for agent in self.agents:
            if agent not in actions:
                raise InputError(f"step(): no action for live agent {agent!r}")
            a = actions[agent]
            if not self.action_spaces[agent].contains(a):
                raise InputError(f"step(): agent {agent!r} expects 0 or 1, got {a!r}")
            proposals.append(int(a))
        selection = self.management.select(proposals)
        out = self._episode.step(
            selection.env_action, self.np_random, self.max_cycles, self.forbidden_reward
        )
        routed = self.management.route_reward(selection, out.reward, self.np_random)
        live = self.agents
        obs = self._observe(out.result.state)
        masks = self._masks()
        rewards = {a: 0.0 if r is None else float(r) for a, r in zip(live, routed, strict=True)}
        infos = {
            a: {
                "action_mask": masks[a],
                "learns": r is not None,
                "env_action": selection.env_action,
            }
            for a, r in zip(live, routed, strict=True)
        }
        terminations = dict.fromkeys(live, out.result.terminated)
        truncations = dict.fromkeys(live, out.truncated)
        if out.result.terminated or out.truncated:
            self.agents = []  # the episode ends for all agents at once
        return obs, rewards, terminations, truncations, infos

    def render(self) -> str | np.ndarray | None:
        """The current full state as text (``"ansi"``) or an RGB image (``"rgb_array"``);
        None when no render mode was chosen."""
        return render(self._episode, self.render_mode, self.max_cycles)

    def close(self) -> None:
        """Nothing to release (no window, no subprocess)."""

    def state(self) -> np.ndarray:
        """The full state vector ``[a_1 .. a_n, tl_1 .. tl_c]`` (in :attr:`state_space`).

        Raises:
            InputError: before the first reset.
        """
        if self._episode.state is None:
            raise InputError("state(): call reset() first")
        return np.array(self._episode.state, dtype=np.int64)

    # -- helpers ---------------------------------------------------------------------------
    def _observe(self, state: tuple[int, ...]) -> dict[str, np.ndarray]:
        reduced = self.management.decompose(state)
        return {
            a: np.array(reduced[i], dtype=np.int64)
            for i, a in enumerate(self.possible_agents)
            if a in self.agents
        }

    def _masks(self) -> dict[str, np.ndarray]:
        # agent i's Pick&Place is environment action i; None is always permitted
        env_mask = self._episode.action_mask()
        return {
            a: np.array([1, env_mask[i + 1]], dtype=np.int8)
            for i, a in enumerate(self.possible_agents)
        }


def parallel_env(**kwargs: Any) -> AssemblyCellParallelEnv:
    """The parallel environment (PettingZoo's module convention); kwargs as the class."""
    return AssemblyCellParallelEnv(**kwargs)


def env(**kwargs: Any) -> Any:
    """The same environment in PettingZoo's AEC form (agents act in turn, tl_1 first;
    the management acts once every agent has proposed)."""
    return parallel_to_aec(AssemblyCellParallelEnv(**kwargs))
