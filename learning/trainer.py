"""Single- and multi-agent Q-learning: one visible training loop over compiled batches."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from learning import kernel as K
from learning.config import ARBITER_CODES, NONE_STEP_CODES, LearnerConfig
from learning.exact import ExactEvaluation, evaluate_actions, policy_actions
from learning.qtable import QTables
from learning.seeding import EVAL, TRAIN, kernel_rng
from learning.time_exact import TimedEvaluation, evaluate_timed
from sbc.errors import ConfigError
from sbc.mdp import MAX_DENSE_STATES, state_space
from sbc.product import Product, validate_tls
from sbc.timing import CellTiming

#: Dense states the learning curve may evaluate in all (about a microsecond each).
CURVE_WORK = 1_250_000
#: The first curve point is at 1/CURVE_SPAN of the run.
CURVE_SPAN = 200


@dataclass(frozen=True)
class Evaluation:
    """Greedy evaluation over seeded episodes (a sampled estimate; see
    :mod:`learning.exact` for the exact figures).

    Attributes:
        episodes: Episodes run.
        success: Fraction of episodes that completed the assembly.
        mean_cycles: Mean cycles of the successful episodes (nan if none).
        forbidden: Episodes aborted by a forbidden action.
        truncated: Episodes cut at the cycle cap.
        missing: Episodes that met a state missing from a strategy table.
        cycles_std: Sample standard deviation of the cycles of successful episodes.
    """

    episodes: int
    success: float
    mean_cycles: float
    forbidden: int
    truncated: int
    missing: int
    cycles_std: float = math.nan

    @staticmethod
    def from_stats(stats: np.ndarray) -> Evaluation:
        eps = int(stats[K.ST_EPISODES])
        succ = int(stats[K.ST_SUCCESS])
        mean = float(stats[K.ST_CYCLES]) / succ if succ else math.nan
        std = math.nan
        if succ > 1:
            var = (float(stats[K.ST_CYCLES_SQ]) - succ * mean * mean) / (succ - 1)
            std = math.sqrt(max(var, 0.0))
        return Evaluation(
            episodes=eps,
            success=succ / eps if eps else 0.0,
            mean_cycles=mean,
            forbidden=int(stats[K.ST_FORBIDDEN]),
            truncated=int(stats[K.ST_TRUNCATED]),
            missing=int(stats[K.ST_MISSING]),
            cycles_std=std,
        )

    @property
    def mean_cycles_ci95(self) -> float:
        """Half-width of the 95 % confidence interval of ``mean_cycles`` (normal approx.)."""
        succ = round(self.success * self.episodes)
        return 1.96 * self.cycles_std / math.sqrt(succ) if succ > 1 else math.nan

    @property
    def success_ci95(self) -> tuple[float, float]:
        """Wilson 95 % confidence interval of ``success``."""
        n, p, z = self.episodes, self.success, 1.96
        if n == 0:
            return (0.0, 1.0)
        centre = (p + z * z / (2 * n)) / (1 + z * z / n)
        half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
        return (max(0.0, centre - half), min(1.0, centre + half))


@dataclass
class CurvePoint:
    """One point of the learning curve."""

    episodes: int
    steps: int
    train_seconds: float
    evaluation: ExactEvaluation | TimedEvaluation


@dataclass
class Learner:
    """A Q-learner (one agent or c agents with management) for one product and belt.

    Create with :meth:`create`; :meth:`train` runs (more) episodes; :meth:`action`
    gives the derived overall strategy's action for a full state. With the time
    objective, ``timing`` is the cell's belt clock and task times.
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
    timing: CellTiming | None = None

    @staticmethod
    def create(
        product: Product, tls: int, config: LearnerConfig, timing: CellTiming | None = None
    ) -> Learner:
        """A fresh learner with empty Q-matrices and DS, seeded from ``config.seed``.

        Raises:
            ConfigError: if the time objective has no ``timing`` (or one for another
                cell), or the cycles objective is given one.
        """
        validate_tls(tls)
        check_timing(product, tls, config, timing)
        if config.agents == "single":
            tables = QTables(1, tls + 1)
        else:
            tables = QTables(1 if config.shared_q else tls, 2)
        return Learner(product, tls, config, tables, kernel_rng(config.seed, TRAIN), timing=timing)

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
    def curve_points(self) -> int:
        """Learning-curve points: ``config.curve_points``, fewer where one exact
        evaluation is costly (the curve stays within about a second), none beyond the
        exact evaluator's reach."""
        size = state_space(self.product, self.tls).size
        if size > MAX_DENSE_STATES:
            return 0
        return min(self.config.curve_points, max(2, CURVE_WORK // size))

    def curve_episodes(self) -> frozenset[int]:
        """Where the learning curve is evaluated: :attr:`curve_points` episodes spaced
        geometrically from 1/200 of the run to its end (early learning is fast, so a
        linear spacing would show nothing of it)."""
        total, points = self.total_episodes, self.curve_points
        if points < 1:
            return frozenset()
        if points == 1:
            return frozenset({total})
        first = max(1.0, total / CURVE_SPAN)
        ratio = (total / first) ** (1.0 / (points - 1))
        return frozenset(
            {max(1, min(total, round(first * ratio**k))) for k in range(points)} | {total}
        )

    @property
    def explored_states(self) -> list[int]:
        """Explored states per Q-matrix (one entry for a single agent or a shared Q)."""
        return [int(x) for x in self.tables.n_rows]

    # -- training -----------------------------------------------------------------------
    def _time_tables(self) -> tuple[bool, np.ndarray, np.ndarray]:
        """``(timed, disc, shifts)`` of the kernel's :class:`~learning.kernel.Run`."""
        if self.timing is None:
            return (False, *K.untimed_tables(self.n_parts, self.tls))
        seconds, shifts = self.timing.tables()
        cycles = seconds / float(self.timing.belt.cycle_s)
        return True, self.config.gamma**cycles, shifts

    def _run_batch(self, ep_end: int) -> None:
        cfg = self.config
        timed, disc, shifts = self._time_tables()
        run = K.make_run(
            prereq=self.prereq, n=self.n_parts, c=self.tls, bits=self.bits,
            ep_start=self.episode, ep_end=ep_end, alpha_start=cfg.alpha,
            alpha_end=cfg.final_alpha, gamma=cfg.gamma, eps_start=cfg.epsilon_start,
            eps_end=cfg.epsilon_end, decay_episodes=cfg.exploration_fraction * self.total_episodes,
            alpha_decay_start=cfg.alpha_decay_start * self.total_episodes,
            alpha_decay_episodes=(1.0 - cfg.alpha_decay_start) * self.total_episodes,
            max_cycles=cfg.max_cycles, forbidden_reward=cfg.forbidden_reward,
            none_learns=NONE_STEP_CODES[cfg.none_step], shared=cfg.shared_q,
            timed=timed, disc=disc, shifts=shifts, arbiter=ARBITER_CODES[cfg.arbiter],
        )  # fmt: skip
        train = K.train_multi if self.multi else K.train_single
        while self.episode < ep_end:
            t = self.tables
            done = train(
                run._replace(ep_start=self.episode), self.rng, t.keys, t.rows, t.n_rows, t.q,
                t.visits, t.shift, self.stats,
            )  # fmt: skip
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

        The learning curve is recorded at :meth:`curve_episodes`. Batches end there and
        at multiples of ``checkpoint_every``; the draws do not depend on where batches
        end, so a run checkpointed and resumed makes exactly the same draws as an
        uninterrupted one.

        Args:
            episodes: Episode count to reach (absolute, so that a resumed run continues).
            progress: Called with the number of episodes just completed.
            stop: Called after every batch; training ends early when it returns True.
            checkpoint_every: Call ``on_checkpoint`` every this many episodes.
            on_checkpoint: Receives the learner at each checkpoint boundary.
        """
        target = self.total_episodes if episodes is None else episodes
        marks = self.curve_episodes()
        every = checkpoint_every or 0
        while self.episode < target:
            nxt = min([target, *(e for e in marks if e > self.episode)])
            if every:
                nxt = min(nxt, (self.episode // every + 1) * every)
            before = self.episode
            t0 = time.perf_counter()
            self._run_batch(nxt)
            self.train_seconds += time.perf_counter() - t0
            if progress is not None:
                progress(self.episode - before)
            if self.episode in marks:
                self.curve.append(
                    CurvePoint(
                        self.episode,
                        int(self.stats[K.ST_STEPS]),
                        self.train_seconds,
                        self.evaluate_exact(detail=False),
                    )  # fmt: skip
                )
            if on_checkpoint is not None and every and self.episode % every == 0:
                on_checkpoint(self)
            if stop is not None and stop(self):
                break

    # -- the derived strategy -----------------------------------------------------------
    def policy(self) -> K.Policy:
        """The kernel's view of the derived overall strategy."""
        mode = K.MODE_MULTI if self.multi else K.MODE_SINGLE
        tie_pick = self.multi and self.config.tie_break == "pick"
        arbiter = ARBITER_CODES[self.config.arbiter] if self.multi else 0
        return self.tables.policy(mode, self.config.shared_q, tie_pick, arbiter)

    def dense_actions(self) -> np.ndarray:
        """The derived strategy's action in every state of :func:`sbc.mdp.state_space`."""
        return policy_actions(state_space(self.product, self.tls), self.policy())

    def evaluate_exact(self, detail: bool = True) -> ExactEvaluation | TimedEvaluation:
        """Exact figures of the derived strategy (policy evaluation, no sampling): on
        the paper's model, or on the time-aware model with the time objective."""
        space = state_space(self.product, self.tls)
        if self.timing is not None:
            return evaluate_timed(
                space, self.dense_actions(), self.timing, self.config.max_cycles, detail
            )
        return evaluate_actions(space, self.dense_actions(), self.config.max_cycles, detail)

    def evaluate(self, episodes: int | None = None, seed: int | None = None) -> Evaluation:
        """Sampled evaluation of the derived strategy on seeded episodes (the paper's
        model only: the time objective's figures are exact, or sampled by the line)."""
        cfg = self.config
        if self.timing is not None:
            raise ConfigError("sampled evaluation: only for the cycles objective")
        rng = kernel_rng(cfg.eval_seed if seed is None else seed, EVAL)
        stats = K.evaluate(
            self.policy(), rng, self.prereq, self.n_parts, self.tls, self.bits,
            cfg.eval_episodes if episodes is None else episodes, cfg.max_cycles,
        )  # fmt: skip
        return Evaluation.from_stats(stats)

    def action(self, mask: int, tl_parts: tuple[int, ...] | list[int]) -> int:
        """The derived overall strategy's action (the management rule for c agents)."""
        tls = np.asarray(tl_parts, dtype=np.int64)
        return int(K.policy_action(self.policy(), mask, tls, self.n_parts, self.bits))

    def agent_action(self, agent: int, mask: int, part: int) -> int:
        """Agent ``agent``'s (1-based) greedy action on its reduced state (multi only)."""
        table = 0 if self.config.shared_q else agent - 1
        return int(K.agent_proposal(self.policy(), table, mask, part, self.n_parts))


def check_timing(
    product: Product, tls: int, config: LearnerConfig, timing: CellTiming | None
) -> None:
    """A timing is given exactly for the time objective, and fits the cell.

    Raises:
        ConfigError: naming what does not fit.
    """
    if config.objective == "time" and timing is None:
        raise ConfigError("objective 'time': needs the cell's timing (a layout and a robot)")
    if config.objective == "cycles" and timing is not None:
        raise ConfigError("objective 'cycles': the paper's model takes no timing")
    if timing is not None and (timing.tls != tls or timing.n_parts != product.n_parts):
        raise ConfigError(
            f"timing {timing.source!r}: made for c = {timing.tls} and {timing.n_parts} "
            f"parts, not c = {tls} and {product.n_parts}"
        )
