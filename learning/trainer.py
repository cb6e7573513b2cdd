"""Single- and multi-agent Q-learning: one visible training loop over compiled batches."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from learning import kernel as K
from learning.config import LearnerConfig
from learning.qtable import QTables
from learning.seeding import EVAL, TRAIN, kernel_rng
from sbc.product import Product, validate_tls


@dataclass(frozen=True)
class Evaluation:
    """Greedy evaluation over seeded episodes.

    Attributes:
        episodes: Episodes run.
        success: Fraction of episodes that completed the assembly.
        mean_cycles: Mean cycles of the successful episodes (nan if none).
        forbidden: Episodes aborted by a forbidden action.
        truncated: Episodes cut at the cycle cap.
        missing: Episodes that met a state missing from a strategy table.
    """

    episodes: int
    success: float
    mean_cycles: float
    forbidden: int
    truncated: int
    missing: int

    @staticmethod
    def from_stats(stats: np.ndarray) -> Evaluation:
        eps = int(stats[K.ST_EPISODES])
        succ = int(stats[K.ST_SUCCESS])
        return Evaluation(
            episodes=eps,
            success=succ / eps if eps else 0.0,
            mean_cycles=float(stats[K.ST_CYCLES]) / succ if succ else float("nan"),
            forbidden=int(stats[K.ST_FORBIDDEN]),
            truncated=int(stats[K.ST_TRUNCATED]),
            missing=int(stats[K.ST_MISSING]),
        )


@dataclass
class CurvePoint:
    """One point of the learning curve."""

    episodes: int
    steps: int
    train_seconds: float
    evaluation: Evaluation


@dataclass
class Learner:
    """A Q-learner (one agent or c agents with management) for one product and belt.

    Create with :meth:`create`; :meth:`train` runs (more) episodes; :meth:`action`
    gives the derived overall strategy's action for a full state.
    """

    product: Product
    tls: int
    config: LearnerConfig
    tables: QTables
    rng: np.ndarray
    episode: int = 0
    stats: np.ndarray = field(default_factory=lambda: np.zeros(K.N_STATS, dtype=np.int64))
    train_seconds: float = 0.0
    curve: list[CurvePoint] = field(default_factory=list)

    @staticmethod
    def create(product: Product, tls: int, config: LearnerConfig) -> Learner:
        """A fresh learner with empty Q-matrices and DS, seeded from ``config.seed``."""
        validate_tls(tls)
        if config.agents == "single":
            tables = QTables(1, tls + 1)
        else:
            tables = QTables(1 if config.shared_q else tls, 2)
        return Learner(product, tls, config, tables, kernel_rng(config.seed, TRAIN))

    # -- derived constants ------------------------------------------------------------
    @property
    def n_parts(self) -> int:
        return self.product.n_parts

    @property
    def bits(self) -> int:
        """Bits per TL in a state key."""
        return int(self.n_parts).bit_length()

    @property
    def prereq(self) -> np.ndarray:
        return np.array(self.product.prerequisite_masks, dtype=np.int64)

    @property
    def multi(self) -> bool:
        return self.config.agents == "multi"

    @property
    def total_episodes(self) -> int:
        return self.config.resolved_episodes(self.tls)

    @property
    def explored_states(self) -> list[int]:
        """Explored states per Q-matrix (one entry for a single agent or a shared Q)."""
        return [int(x) for x in self.tables.n_rows]

    # -- training -----------------------------------------------------------------------
    def _run_batch(self, ep_end: int) -> None:
        cfg = self.config
        decay = cfg.exploration_fraction * self.total_episodes
        while self.episode < ep_end:
            t = self.tables
            args = (
                self.rng, self.prereq, self.n_parts, self.tls,
            )  # fmt: skip
            common = (
                t.keys, t.rows, t.n_rows, t.q, self.episode, ep_end, cfg.alpha, cfg.final_alpha, cfg.gamma,
                cfg.epsilon_start, cfg.epsilon_end, decay, cfg.max_cycles,
                cfg.forbidden_reward, self.stats,
            )  # fmt: skip
            if self.multi:
                done = K.train_multi(*args, t.shift, cfg.shared_q, *common)
            else:
                done = K.train_single(*args, self.bits, t.shift, *common)
            self.episode = int(done)
            if self.episode < ep_end:
                self.tables.grow()

    def train(
        self,
        episodes: int | None = None,
        progress: Callable[[int], None] | None = None,
        stop: Callable[[Learner], bool] | None = None,
        checkpoint_every: int | None = None,
        on_checkpoint: Callable[[Learner], None] | None = None,
    ) -> None:
        """Train until ``episodes`` (default: the config's total) have been run.

        The learning curve is recorded at ``config.curve_points`` evenly spaced points.
        Batches end at curve points and at multiples of ``checkpoint_every``, so a run
        checkpointed and resumed makes exactly the same draws as an uninterrupted one.

        Args:
            episodes: Episode count to reach (absolute, so that a resumed run continues).
            progress: Called with the number of episodes just completed.
            stop: Called after every batch; training ends early when it returns True.
            checkpoint_every: Call ``on_checkpoint`` every this many episodes.
            on_checkpoint: Receives the learner at each checkpoint boundary.
        """
        target = self.total_episodes if episodes is None else episodes
        step = max(1, self.total_episodes // self.config.curve_points)
        every = checkpoint_every or 0
        while self.episode < target:
            nxt = min(target, (self.episode // step + 1) * step)
            if every:
                nxt = min(nxt, (self.episode // every + 1) * every)
            before = self.episode
            t0 = time.perf_counter()
            self._run_batch(nxt)
            self.train_seconds += time.perf_counter() - t0
            if progress is not None:
                progress(self.episode - before)
            if self.episode % step == 0 or self.episode == self.total_episodes:
                self.curve.append(
                    CurvePoint(
                        self.episode,
                        int(self.stats[K.ST_STEPS]),
                        self.train_seconds,
                        self.evaluate(),
                    )  # fmt: skip
                )
            if on_checkpoint is not None and every and self.episode % every == 0:
                on_checkpoint(self)
            if stop is not None and stop(self):
                break

    # -- the derived strategy -----------------------------------------------------------
    def evaluate(self, episodes: int | None = None, seed: int | None = None) -> Evaluation:
        """Evaluate the greedy overall strategy on seeded episodes (exploration off)."""
        cfg = self.config
        rng = kernel_rng(cfg.eval_seed if seed is None else seed, EVAL)
        t = self.tables
        mode = K.MODE_MULTI if self.multi else K.MODE_SINGLE
        stats = K.evaluate(
            mode, rng, self.prereq, self.n_parts, self.tls, self.bits, t.shift, t.keys, t.rows,
            t.q, cfg.shared_q, cfg.eval_episodes if episodes is None else episodes, cfg.max_cycles,
        )  # fmt: skip
        return Evaluation.from_stats(stats)

    def action(self, mask: int, tl_parts: tuple[int, ...] | list[int]) -> int:
        """The derived overall strategy's action (the management rule for c agents)."""
        t = self.tables
        mode = K.MODE_MULTI if self.multi else K.MODE_SINGLE
        tls = np.asarray(tl_parts, dtype=np.int64)
        return int(
            K.policy_action(
                mode,
                mask,
                tls,
                self.n_parts,
                self.bits,
                t.shift,
                t.keys,
                t.rows,
                t.q,
                self.config.shared_q,
            )  # fmt: skip
        )

    def agent_action(self, agent: int, mask: int, part: int) -> int:
        """Agent ``agent``'s (1-based) greedy action on its reduced state (multi only)."""
        t = self.tables
        table = 0 if self.config.shared_q else agent - 1
        key = K.encode_agent(mask, part, self.n_parts)
        row = K.find_row(t.keys, t.rows, table, key, t.shift)
        return int(K.det_greedy(t.q, table, row, 2))
