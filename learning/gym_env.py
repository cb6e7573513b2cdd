"""The single-agent view of the assembly cell as a ``gymnasium.Env``.

``gymnasium.make("sbc/AssemblyCell-v0", tls=3)`` works after ``import learning``. The
environment is a thin adapter over :class:`learning.model.CellModel` (the same T and R
as the compiled kernel); see ``docs/gymnasium.md``.

- Observation: the state vector ``[a_1 .. a_n, tl_1 .. tl_c]`` as an int64 array in
  ``MultiDiscrete([n + 1] * (n + c))`` (``a_p`` is 0 or p, ``tl_k`` in 0..n).
- Action: ``Discrete(c + 1)``; 0 = None (wait one cycle), k = Pick&Place from TL k.
- Reward: 1.0 when the action completes the assembly (terminated), else 0.0. A
  forbidden action (rules 1-6) terminates the episode with ``forbidden_reward``
  (default -1.0): a finite stand-in for the paper's -inf; the state stays unchanged.
- Truncation: after ``max_cycles`` steps without termination.
- ``info``: ``action_mask`` (int8 over the c + 1 actions, 1 = permitted), ``cycles``
  (steps so far); after a step also ``forbidden`` (bool), ``new_part`` (the part drawn
  for TL 1) and, for a forbidden action, ``reason`` (which rule it broke).
- Speed: the episode is stepped on integer codes by :class:`learning.fast_episode.
  FastEpisode` (the rules of :class:`learning.envs.CellEpisode`, per-mask rows, cached
  arrays, the new parts drawn from ``np_random`` 256 at a time — the same values as one
  draw per step). ``gymnasium.make_vec`` gives the compiled vector environment,
  :class:`learning.vector_env.AssemblyCellVectorEnv`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from learning.envs import RENDER_MODES, cell_settings, register, render
from learning.fast_episode import FastEpisode
from learning.model import DEFAULT_MAX_CYCLES, FORBIDDEN_REWARD, CellModel
from sbc.kernel.errors import InputError
from sbc.kernel.product import Product


class AssemblyCellEnv(gym.Env[np.ndarray, np.int64]):
    """One agent choosing None or a Pick&Place per belt cycle (Section 3 of the paper).

    Args:
        tls: Number of transfer locations c (1..8).
        product: A :class:`~sbc.kernel.product.Product`, a product TOML path, or None for the
            paper's 8-part module (:func:`sbc.kernel.product.default_product`).
        max_cycles: Cycle cap after which a running episode is truncated.
        forbidden_reward: Reward of a forbidden action; finite and negative.
        render_mode: None, ``"ansi"`` (text) or ``"rgb_array"`` (uint8 image).

    Raises:
        CellError: for a bad ``tls``.
        ProductError: for an unreadable or invalid product file.
        ConfigError: for any other bad argument.
    """

    metadata: dict[str, Any] = {"render_modes": list(RENDER_MODES), "render_fps": 4}
    # Set by CellSettings.apply in __init__.
    model: CellModel
    max_cycles: int
    forbidden_reward: float

    def __init__(
        self,
        tls: int = 1,
        product: Product | str | Path | None = None,
        max_cycles: int = DEFAULT_MAX_CYCLES,
        forbidden_reward: float = FORBIDDEN_REWARD,
        render_mode: str | None = None,
    ) -> None:
        cell_settings(tls, product, max_cycles, forbidden_reward, render_mode).apply(self)
        n, c = self.model.n_parts, self.model.tls
        self.observation_space = spaces.MultiDiscrete([n + 1] * (n + c), dtype=np.int64)
        self.action_space = spaces.Discrete(c + 1)
        self._episode = FastEpisode(self.model)
        self._tls = c

    # -- Gymnasium API -----------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode: empty assembly, every TL uniform in 0..n.

        Args:
            seed: Seeds ``self.np_random`` (start belt and every new part); None keeps
                the current generator (a fresh random one on the first reset).
            options: Accepted for API compatibility; unused.
        """
        super().reset(seed=seed)
        if seed is not None:
            self._episode.draws.clear()  # a new generator: forget the values drawn ahead
        return self._episode.reset(self.np_random)

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """Apply one action, then (if permitted) the belt shifts and a part arrives.

        Raises:
            InputError: for an action outside ``Discrete(c + 1)``, or when stepping
                before :meth:`reset` or after the episode ended.
        """
        if type(action) is not int or not 0 <= action <= self._tls:  # the fast path: an int
            if not self.action_space.contains(action):
                raise InputError(f"step(): expected an action in 0..{self._tls}, got {action!r}")
            action = int(action)
        rng = self._np_random  # set by reset(); the episode refuses a step before it
        return self._episode.step(action, rng, self.max_cycles, self.forbidden_reward)  # type: ignore[arg-type]

    def render(self) -> str | np.ndarray | None:
        """The current state as text (``"ansi"``) or an RGB image (``"rgb_array"``).

        Returns None (with a Gymnasium warning) when no render mode was chosen.
        """
        if self.render_mode is None:
            gym.logger.warn(
                "render() called without a render_mode; pass render_mode='ansi' or 'rgb_array'"
            )
            return None
        return render(self._episode, self.render_mode, self.max_cycles)

    # -- extras --------------------------------------------------------------------------
    @property
    def state(self) -> tuple[int, ...] | None:
        """The current state vector (None before the first reset)."""
        return self._episode.state

    def action_masks(self) -> np.ndarray:
        """The permitted actions of the current state (int8; the ``MaskablePPO`` hook)."""
        return self._episode.action_mask()

    @property
    def np_random(self) -> np.random.Generator:
        """The environment's generator (Gymnasium's; seeded by ``reset(seed=...)``)."""
        return gym.Env.np_random.fget(self)  # type: ignore[attr-defined]

    @np_random.setter
    def np_random(self, value: np.random.Generator) -> None:
        gym.Env.np_random.fset(self, value)  # type: ignore[attr-defined]
        self._episode.draws.clear()  # the values drawn ahead came from the old generator


register()  # importing the adapter makes gymnasium.make("sbc/AssemblyCell-v0") work
