"""Many assembly cells at once as a ``gymnasium.vector.VectorEnv``, stepped in compiled code.

``gymnasium.make_vec("sbc/AssemblyCell-v0", num_envs=1024, tls=3)`` (the id's vector entry
point) or ``AssemblyCellVectorEnv(num_envs=1024, tls=3)``. Every sub-environment is the
single-agent environment :class:`learning.gym_env.AssemblyCellEnv` — same observations,
actions, rewards, terminations, truncations — and the batch behaves as Gymnasium's
``SyncVectorEnv`` over it does, value for value (the tests compare the two step by step):

- **Autoreset**: next step (``AutoresetMode.NEXT_STEP``, Gymnasium's default). The step
  after a sub-environment's episode ended resets it: its action is ignored, it returns the
  new start observation, reward 0, not terminated, not truncated.
- **Random draws**: sub-environment i has its own generator, seeded with ``seed + i`` by
  ``reset(seed=seed)`` (a list of seeds gives one each; ``reset()`` without a seed keeps
  the generators, fresh random ones the first time). It draws exactly what the scalar
  environment draws: ``c`` values for a start belt, then one per step (also for a
  forbidden action). The values are taken from a buffer filled from the generator
  :data:`BUFFER` at a time, which leaves the sequence unchanged.
- **info**: ``action_mask`` ``(num_envs, c + 1)`` int8 and ``cycles``; after a step also
  ``forbidden`` and ``new_part`` — each with its ``_key`` mask of the sub-environments that
  report it (``forbidden`` and ``new_part`` are absent for those just reset, and the
  keys are missing when every sub-environment was reset), as
  ``SyncVectorEnv`` assembles them. Not reported: the scalar environment's ``reason``
  text (ask :meth:`learning.model.CellModel.forbidden_reason`); no rendering.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv

from learning.envs import cell_settings
from learning.model import DEFAULT_MAX_CYCLES, FORBIDDEN_REWARD, CellModel
from learning.vector_kernel import reset_all, step_all, write_views
from sbc.kernel.errors import ConfigError, InputError
from sbc.kernel.product import Product

#: Random values buffered per sub-environment (one byte each; refilled when fewer than c
#: are left, so that a generator is called once per ~2,000 steps of its sub-environment).
BUFFER = 2048


class AssemblyCellVectorEnv(VectorEnv):
    """``num_envs`` independent cells stepped together (see the module doc).

    Args:
        num_envs: Number of sub-environments (>= 1).
        tls: Transfer locations c (1..8).
        product: A Product, a product TOML path, or None for the paper's module.
        max_cycles: Cycle cap after which a running episode is truncated.
        forbidden_reward: Reward of a forbidden action; finite and negative.
        render_mode: Only None (the batch is not rendered).

    Raises:
        ConfigError: for a bad ``num_envs`` or ``render_mode`` (and as the scalar
            environment raises for the other arguments).
    """

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        tls: int = 1,
        product: Product | str | Path | None = None,
        max_cycles: int = DEFAULT_MAX_CYCLES,
        forbidden_reward: float = FORBIDDEN_REWARD,
        render_mode: str | None = None,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ConfigError(f"num_envs: expected a positive integer, got {num_envs!r}")
        if render_mode is not None:
            raise ConfigError(f"render_mode: the vector environment has none, got {render_mode!r}")
        settings = cell_settings(tls, product, max_cycles, forbidden_reward, None)
        self.model: CellModel = settings.model
        self.max_cycles = settings.max_cycles
        self.forbidden_reward = settings.forbidden_reward
        self.render_mode = None
        self.num_envs = num_envs
        n, c = self.model.n_parts, self.model.tls
        self._prereq = np.array(self.model.product.prerequisite_masks, dtype=np.int64)
        self._full = (1 << n) - 1
        self.single_observation_space = spaces.MultiDiscrete([n + 1] * (n + c), dtype=np.int64)
        self.single_action_space = spaces.Discrete(c + 1)
        self.observation_space = spaces.MultiDiscrete(
            np.full((num_envs, n + c), n + 1), dtype=np.int64
        )
        self.action_space = spaces.MultiDiscrete(np.full(num_envs, c + 1), dtype=np.int64)
        e = num_envs
        self._mi = np.zeros(e, dtype=np.int64)  # bit masks of the mounted parts
        self._ok = np.zeros(e, dtype=np.int64)  # bit p: part p may be mounted
        self._sv = np.zeros((e, n + c), dtype=np.int64)  # the state vectors
        self._cycles = np.zeros(e, dtype=np.int64)
        self._pending = np.zeros(e, dtype=np.bool_)
        self._draws = np.zeros((e, BUFFER), dtype=np.int8)  # parts <= 24: compact rows
        self._pos = np.full(e, BUFFER, dtype=np.int64)  # empty until the first reset
        self._rngs: list[np.random.Generator] | None = None
        self._started = False
        self._low = True  # some buffer may hold fewer than c values

    # -- random values ---------------------------------------------------------------------
    def _seed(self, seed: int | list[int] | None) -> None:
        if seed is None:
            if self._rngs is None:
                self._rngs = [seeding.np_random(None)[0] for _ in range(self.num_envs)]
            return
        if isinstance(seed, int) and not isinstance(seed, bool):
            seeds = [seed + i for i in range(self.num_envs)]  # as SyncVectorEnv seeds them
        elif isinstance(seed, list | tuple) and len(seed) == self.num_envs:
            seeds = [int(s) for s in seed]
        else:
            raise InputError(f"reset(): seed must be None, an int or {self.num_envs} ints")
        self._rngs = [seeding.np_random(s)[0] for s in seeds]
        self._pos[:] = BUFFER  # forget values drawn from the old generators
        self._low = True

    def _refill(self, need: int) -> None:
        """Top up every buffer holding fewer than ``need`` values (order kept)."""
        assert self._rngs is not None
        high = self.model.n_parts + 1
        for e in np.flatnonzero(self._pos > BUFFER - need).tolist():
            left = BUFFER - int(self._pos[e])
            self._draws[e, :left] = self._draws[e, BUFFER - left :]
            # drawn as int64 (the dtype decides NumPy's algorithm: the scalar env's stream)
            self._draws[e, left:] = self._rngs[e].integers(0, high, size=BUFFER - left)
            self._pos[e] = 0
        self._low = False

    # -- Gymnasium API -------------------------------------------------------------------------
    def reset(
        self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode in every sub-environment.

        Args:
            seed: None, an int (sub-environment i gets ``seed + i``) or one int each.
            options: Accepted for API compatibility; unused.

        Raises:
            InputError: for a malformed seed.
        """
        self._seed(seed)
        if seed is not None:
            self._np_random, self._np_random_seed = seeding.np_random(
                seed if isinstance(seed, int) else None
            )
        n, c = self.model.n_parts, self.model.tls
        self._refill(c)
        reset_all(
            self._mi, self._ok, self._sv, self._cycles, self._pending, self._draws, self._pos,
            self._prereq, n, c,
        )  # fmt: skip
        self._started = True
        self._low = True  # the start belts took c values: check before the next step
        obs, amask = self._views()
        return obs, self._info(amask)

    def step(
        self, actions: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One action per sub-environment (0 = None, k = Pick&Place on TL k).

        Raises:
            InputError: before :meth:`reset`, or for actions that are not ``num_envs``
                integers in 0..c.
        """
        if not self._started:
            raise InputError("step(): call reset() first")
        acts = np.asarray(actions)
        e, n, c = self.num_envs, self.model.n_parts, self.model.tls
        if acts.shape != (e,) or acts.dtype.kind not in "iu":
            raise InputError(f"step(): expected {e} integer actions in 0..{c}")
        if acts.dtype != np.int64:
            acts = acts.astype(np.int64)
        if self._low:
            self._refill(c)
        obs = np.empty((e, n + c), dtype=np.int64)
        amask = np.empty((e, c + 1), dtype=np.int8)
        rew = np.empty(e)
        term = np.empty(e, dtype=np.bool_)
        trunc = np.empty(e, dtype=np.bool_)
        new_part = np.empty(e, dtype=np.int64)
        forbidden = np.empty(e, dtype=np.bool_)
        stepped = np.empty(e, dtype=np.bool_)
        code = step_all(
            acts, self._mi, self._ok, self._sv, self._cycles, self._pending, self._draws, self._pos,
            self._prereq, n, c, self._full, self.max_cycles, self.forbidden_reward,
            obs, rew, term, trunc, amask, new_part, forbidden, stepped,
        )  # fmt: skip
        if code >= 0:
            raise InputError(f"step(): expected {e} integer actions in 0..{c}, got {acts[code]}")
        self._low = code == -2
        info = self._info(amask)
        if stepped.any():  # as SyncVectorEnv: no key when every sub-environment was reset
            info["forbidden"], info["_forbidden"] = forbidden, stepped
            info["new_part"], info["_new_part"] = new_part, stepped.copy()
        return obs, rew, term, trunc, info

    def _views(self) -> tuple[np.ndarray, np.ndarray]:
        e, n, c = self.num_envs, self.model.n_parts, self.model.tls
        obs = np.empty((e, n + c), dtype=np.int64)
        amask = np.empty((e, c + 1), dtype=np.int8)
        write_views(self._ok, self._sv, n, c, obs, amask)
        return obs, amask

    def _info(self, amask: np.ndarray) -> dict[str, Any]:
        every = np.ones(self.num_envs, dtype=np.bool_)
        return {
            "action_mask": amask,
            "_action_mask": every,
            "cycles": self._cycles.copy(),
            "_cycles": every.copy(),
        }
