"""The learner: one visible training loop over compiled batches, for every engine."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from learning import kernel as K
from learning.config import LearnerConfig
from learning.engines import DeferralEngine, Engine, PaperEngine, create_engine
from learning.exact import ExactEvaluation, evaluate_actions
from learning.qtable import QTables
from learning.seeding import EVAL, TRAIN, kernel_rng
from learning.time_exact import TimedEvaluation, evaluate_timed
from sbc.kernel.errors import ConfigError
from sbc.kernel.mdp import MAX_DENSE_STATES, state_space
from sbc.kernel.product import Product, validate_tls
from sbc.kernel.timing import CellTiming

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
    """A learner (one agent, or c agents with management) for one product and belt.

    Create with :meth:`create`; :meth:`train` runs (more) of its budget; :meth:`action`
    gives the derived overall strategy's action for a full state. Which learner runs is
    the config's (:class:`learning.config.LearnerConfig`: preset, agents, management;
    :mod:`learning.engines`). With the time objective, ``timing`` is the cell's belt
    clock and task times.
    """

    product: Product
    tls: int
    config: LearnerConfig
    engine: Engine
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
        """A fresh learner with empty tables, seeded from ``config.seed``.

        Raises:
            ConfigError: if the time objective has no ``timing`` (or one for another
                cell), or the cycles objective is given one.
        """
        validate_tls(tls)
        check_timing(product, tls, config, timing)
        engine = create_engine(config, tls)
        learner = Learner(
            product, tls, config, engine, kernel_rng(config.seed, TRAIN), timing=timing
        )
        if isinstance(engine, DeferralEngine):
            engine.check_keys(learner)
        return learner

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
    def tables(self) -> QTables:
        """The Q-matrices and DS of the paper's learners (preset paper)."""
        if not isinstance(self.engine, PaperEngine):
            raise ConfigError("tables: only the paper's learners (preset 'paper') have Q-matrices")
        return self.engine.tables

    @property
    def budget(self) -> int:
        """The run's budget in :attr:`unit` (``LearnerConfig.budget``)."""
        return self.config.budget(self.tls)

    @property
    def unit(self) -> str:
        """``"episodes"`` or ``"steps"``: what the budget counts."""
        return self.config.budget_unit

    @property
    def done(self) -> int:
        """How much of the budget has run, in :attr:`unit`."""
        return self.episode if self.unit == "episodes" else int(self.stats[K.ST_STEPS])

    @property
    def total_episodes(self) -> int:
        """The budget, in its unit (the name predates step budgets)."""
        return self.budget

    @property
    def curve_points(self) -> int:
        """Learning-curve points: ``config.curve_points``, fewer where one exact
        evaluation is costly (the curve stays within about a second), none beyond the
        exact evaluator's reach."""
        size = state_space(self.product, self.tls).size
        if size > MAX_DENSE_STATES:
            return 0
        return min(self.config.curve_points, max(2, CURVE_WORK // size))

    def curve_marks(self) -> frozenset[int]:
        """Where the learning curve is evaluated (in :attr:`unit`): :attr:`curve_points`
        marks spaced geometrically from 1/200 of the run to its end (early learning is
        fast, so a linear spacing would show nothing of it)."""
        total, points = self.budget, self.curve_points
        if points < 1:
            return frozenset()
        if points == 1:
            return frozenset({total})
        first = max(1.0, total / CURVE_SPAN)
        ratio = (total / first) ** (1.0 / (points - 1))
        return frozenset(
            {max(1, min(total, round(first * ratio**k))) for k in range(points)} | {total}
        )

    curve_episodes = curve_marks

    @property
    def explored_states(self) -> list[int]:
        """Explored states per table (one entry for a single agent or a shared Q)."""
        return self.engine.explored_states()

    # -- training -----------------------------------------------------------------------
    def discount_tables(self) -> tuple[bool, np.ndarray, np.ndarray]:
        """``(timed, disc, shifts)`` of the paper's kernel (:class:`learning.kernel.Run`)."""
        if self.timing is None:
            return (False, *K.untimed_tables(self.n_parts, self.tls))
        seconds, shifts = self.timing.tables()
        cycles = seconds / float(self.timing.belt.cycle_s)
        return True, self.config.gamma**cycles, shifts

    def train(
        self,
        until: int | None = None,
        progress: Callable[[int], None] | None = None,
        stop: Callable[[Learner], bool] | None = None,
        checkpoint_every: int | None = None,
        on_checkpoint: Callable[[Learner], None] | None = None,
        episodes: int | None = None,
    ) -> None:
        """Train until ``until`` (default: the whole budget) of the budget has run.

        The learning curve is recorded at :meth:`curve_marks`. Batches end there and at
        multiples of ``checkpoint_every``; the draws do not depend on where batches end
        (a batch ends at the first episode boundary at or after its mark), so a run
        checkpointed and resumed makes exactly the same draws as an uninterrupted one.

        Args:
            until: Budget count to reach, in :attr:`unit` (absolute, so that a resumed
                run continues).
            progress: Called with the budget just used (in :attr:`unit`).
            stop: Called after every batch; training ends early when it returns True.
            checkpoint_every: Call ``on_checkpoint`` every this much of the budget.
            on_checkpoint: Receives the learner at each checkpoint boundary.
            episodes: The former name of ``until`` (episode budgets only).
        """
        if episodes is not None:
            if self.unit != "episodes":
                raise ConfigError("train(episodes=...): this learner's budget counts steps")
            until = episodes
        target = self.budget if until is None else until
        marks = self.curve_marks()
        every = checkpoint_every or 0
        while self.done < target:
            nxt = min([target, *(e for e in marks if e > self.done)])
            if every:
                nxt = min(nxt, (self.done // every + 1) * every)
            before = self.done
            t0 = time.perf_counter()
            self.engine.run(self, nxt)
            self.train_seconds += time.perf_counter() - t0
            if progress is not None:
                progress(self.done - before)
            if any(before < e <= self.done for e in marks):
                self.curve.append(
                    CurvePoint(
                        self.episode,
                        int(self.stats[K.ST_STEPS]),
                        self.train_seconds,
                        self.evaluate_exact(detail=False),
                    )  # fmt: skip
                )
            if on_checkpoint is not None and every and self.done // every > before // every:
                on_checkpoint(self)
            if stop is not None and stop(self):
                break

    # -- the derived strategy -----------------------------------------------------------
    def policy(self) -> K.Policy:
        """The kernel's view of the derived strategy: the paper's learners read their
        Q-matrices; the default learners' strategy is tabulated over every state."""
        if isinstance(self.engine, PaperEngine):
            return self.engine.policy(self)
        from learning.evaluation import table_arrays

        space = state_space(self.product, self.tls)
        actions = self.dense_actions()
        keep = space.masks[np.arange(space.size) // space.belts] != self.product.full_mask
        idx = np.flatnonzero(keep)
        table = dict(zip(space.states(idx), actions[idx].tolist(), strict=True))
        return table_arrays(table, self.n_parts).policy(K.MODE_TABLE)

    def dense_actions(self) -> np.ndarray:
        """The derived strategy's action in every state of :func:`sbc.kernel.mdp.state_space`."""
        return self.engine.dense_actions(self, state_space(self.product, self.tls))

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
        """The derived overall strategy's action in a full state."""
        tls = np.asarray(tl_parts, dtype=np.int64)
        return self.engine.action(self, mask, tls)

    def agent_action(self, agent: int, mask: int, part: int) -> int:
        """Agent ``agent``'s (1-based) greedy action on its reduced state (the paper's
        c agents only)."""
        pol = self.policy()
        table = 0 if self.config.shared_q else agent - 1
        return int(K.agent_proposal(pol, table, mask, part, self.n_parts))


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
    if timing is not None and not timing.tasks.all_reachable:
        # The compiled kernels know the product's rules only; the exact solver and
        # evaluation (learning.time_solver, time_exact) do exclude such picks.
        f, k, p = (int(x) for x in np.argwhere(~np.asarray(timing.tasks.reachable))[0])
        raise ConfigError(
            f"timing {timing.source!r}: part {p + 1} leaves the continuous belt from TL "
            f"{k + 1} before the robot can grasp it ({'first' if f else 'a later'} Pick&Place), "
            "and the learners cannot yet leave such picks out: lengthen 'belt.margin_m'"
        )
