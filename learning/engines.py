"""The learning engines behind :class:`learning.trainer.Learner`: their tables, how a
batch of episodes runs, and how their strategy is read.

- :class:`PaperEngine`: the paper's Q-learning (one agent, or c agents with the index or
  value management), :mod:`learning.kernel`; its budget counts episodes.
- :class:`DynaEngine`: one agent planning on its learned model, :mod:`learning.dyna`.
- :class:`DeferralEngine`: c agents that learn when to let a part pass,
  :mod:`learning.deferral`.

The two default engines count their budget in environment steps. Every engine exposes
its state as named arrays (:meth:`arrays`) for checkpoints and is rebuilt from them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from learning import deferral as DF
from learning import dyna as DY
from learning import kernel as K
from learning.config import ARBITER_CODES, NONE_STEP_CODES, LearnerConfig
from learning.costs import CostRun, make_cost_run
from learning.ds import DS, grown
from learning.kernel_core import belt_digits
from learning.qtable import QTables
from sbc.kernel.errors import ConfigError
from sbc.kernel.mdp import StateSpace

if TYPE_CHECKING:
    from learning.trainer import Learner

#: Largest count with a precomputed step size of the c agents' running means.
_RATE_TABLE = 1 << 20


def cost_run(learner: Learner) -> CostRun:
    """The compiled constants of a default learner's run."""
    n, c = learner.n_parts, learner.tls
    if learner.timing is None:
        seconds = np.ones((2, 2, c + 1, n + 1))
        shifts = np.ones((2, 2, c + 1, n + 1), dtype=np.int64)
    else:
        seconds, shifts = learner.timing.tables()
    return make_cost_run(
        prereq=learner.prereq, n=n, c=c, bits=learner.bits, max_cycles=learner.config.max_cycles,
        timed=learner.timing is not None, seconds=seconds, shifts=shifts,
    )  # fmt: skip


def _limits(learner: Learner, until: int) -> tuple[int, int]:
    """``(step limit, episode limit)`` of a batch that runs to ``until`` of the budget."""
    if learner.unit == "episodes":
        return 1 << 62, until
    return until, 1 << 62


def none_cost(learner: Learner) -> float:
    """What a None costs: one cycle, or one belt cycle of seconds."""
    return 1.0 if learner.timing is None else float(learner.timing.belt.cycle_s)


@dataclass
class PaperEngine:
    """The paper's learners: Q-matrices and DS (:class:`learning.qtable.QTables`)."""

    tables: QTables

    @staticmethod
    def create(config: LearnerConfig, tls: int) -> PaperEngine:
        if config.agents == "single":
            return PaperEngine(QTables(1, tls + 1))
        return PaperEngine(QTables(1 if config.shared_q else tls, 2))

    def run(self, learner: Learner, until: int) -> None:
        cfg, total = learner.config, learner.budget
        timed, disc, shifts = learner.discount_tables()
        run = K.make_run(
            prereq=learner.prereq, n=learner.n_parts, c=learner.tls, bits=learner.bits,
            ep_start=learner.episode, ep_end=until, alpha_start=cfg.alpha,
            alpha_end=cfg.final_alpha, gamma=cfg.gamma, eps_start=cfg.epsilon_start,
            eps_end=cfg.epsilon_final, decay_episodes=cfg.decay_fraction * total,
            alpha_decay_start=cfg.alpha_decay_start * total,
            alpha_decay_episodes=(1.0 - cfg.alpha_decay_start) * total,
            max_cycles=cfg.max_cycles, forbidden_reward=cfg.forbidden_reward,
            none_learns=NONE_STEP_CODES[cfg.none_step], shared=cfg.shared_q,
            timed=timed, disc=disc, shifts=shifts, arbiter=ARBITER_CODES[cfg.arbiter],
        )  # fmt: skip
        train = K.train_multi if cfg.agents == "multi" else K.train_single
        while learner.episode < until:
            t = self.tables
            done = train(
                run._replace(ep_start=learner.episode), learner.rng, t.keys, t.rows, t.n_rows,
                t.q, t.visits, t.shift, learner.stats,
            )  # fmt: skip
            learner.episode = int(done)
            if learner.episode < until:
                self.tables.grow()

    def policy(self, learner: Learner) -> K.Policy:
        cfg = learner.config
        mode = K.MODE_MULTI if cfg.agents == "multi" else K.MODE_SINGLE
        tie_pick = cfg.agents == "multi" and cfg.tie_break == "pick"
        arbiter = ARBITER_CODES[cfg.arbiter] if cfg.agents == "multi" else 0
        return self.tables.policy(mode, cfg.shared_q, tie_pick, arbiter)

    def dense_actions(self, learner: Learner, space: StateSpace) -> np.ndarray:
        from learning.exact import policy_actions

        return policy_actions(space, self.policy(learner))

    def action(self, learner: Learner, mask: int, tls: np.ndarray) -> int:
        return int(K.policy_action(self.policy(learner), mask, tls, learner.n_parts, learner.bits))

    def explored_states(self) -> list[int]:
        return [int(x) for x in self.tables.n_rows]

    def kernels(self, learner: Learner) -> tuple[Any, ...]:
        """The compiled kernels this engine's run calls (training, strategy)."""
        from learning import exact

        train = K.train_multi if learner.config.agents == "multi" else K.train_single
        return (train, exact.dense_policy)


class DynaEngine:
    """One agent's table over full states, its learned model and its rule knowledge
    (the arrays of :func:`learning.dyna.train_dyna`)."""

    #: The compiled kernels its run calls (training, decision tables, strategy).
    KERNELS = (DY.train_dyna, DY.sweep, DY.standard_errors, DY.dyna_actions)

    def __init__(self, actions: int) -> None:
        self.actions = actions
        self.ds = DS(1)
        self.rules = DS(1)
        self.n_blocks = np.zeros(1, dtype=np.int64)
        rows, a = self.ds.capacity, actions
        self.q = np.zeros((rows, a))
        self.qp = np.zeros((rows, a))
        self.qm = np.zeros((rows, a))
        self.n = np.zeros((rows, a), dtype=np.int64)
        self.cost = np.zeros((rows, a))
        self.v = np.zeros(rows)
        self.vp = np.zeros(rows)
        self.blk = np.full((rows, a), -1, dtype=np.int64)
        self.succ = np.full((2 * rows, DY.SLOTS), -1, dtype=np.int32)
        self.cnt = np.zeros((2 * rows, DY.SLOTS), dtype=np.int32)
        self.nxt = np.full(2 * rows, -1, dtype=np.int64)
        self.rule = np.zeros(self.rules.capacity, dtype=np.int8)

    def _grow(self) -> None:
        """Double whatever one more episode could overflow."""
        margin = 1002 * self.actions
        if self.ds.n_rows[0] + margin > self.q.shape[0]:
            self.ds.grow()
            size = self.ds.capacity
            for name, fill in (("q", 0), ("qp", 0), ("qm", 0), ("n", 0), ("cost", 0),
                               ("v", 0), ("vp", 0), ("blk", -1)):  # fmt: skip
                setattr(self, name, grown(getattr(self, name), 0, size, fill))
        if self.n_blocks[0] + margin > self.succ.shape[0]:
            size = 2 * self.succ.shape[0]
            self.succ = grown(self.succ, 0, size, -1)
            self.cnt = grown(self.cnt, 0, size, 0)
            self.nxt = grown(self.nxt, 0, size, -1)
        if self.rules.n_rows[0] + margin > self.rule.shape[0]:
            self.rules.grow()
            self.rule = grown(self.rule, 0, self.rules.capacity, 0)

    def run(self, learner: Learner, until: int) -> None:
        run = cost_run(learner)
        bonus = learner.config.bonus * none_cost(learner)
        steps, episodes = _limits(learner, until)
        while learner.stats[K.ST_STEPS] < steps and learner.stats[K.ST_EPISODES] < episodes:
            self._grow()
            DY.train_dyna(
                run, learner.rng, self.ds.keys, self.ds.rows, self.ds.n_rows, self.q, self.qp,
                self.qm, self.n, self.cost, self.v, self.vp, self.blk, self.succ, self.cnt,
                self.nxt, self.n_blocks, self.rules.keys, self.rules.rows, self.rules.n_rows,
                self.rule, self.ds.shift, self.rules.shift, learner.stats, steps, episodes,
                bonus,
            )  # fmt: skip
        learner.episode = int(learner.stats[K.ST_EPISODES])

    #: Plain sweeps over the learned model before the strategy is read.
    SWEEPS = 10
    #: Sweeps that carry the successors' errors into their predecessors' (see
    #: :func:`learning.dyna.standard_errors`).
    ERROR_PASSES = 3

    def decision_tables(self, learner: Learner) -> tuple[np.ndarray, np.ndarray]:
        """``(q, margin)`` the strategy is read from: the plain values after
        :data:`SWEEPS` sweeps on the learned model (on copies: training goes on from the
        tables as they are) and ``z`` standard errors of each."""
        steps = int(learner.stats[K.ST_STEPS])
        cached = getattr(self, "_decision", None)
        if cached is not None and cached[0] == steps:
            return cached[1], cached[2]
        rows = int(self.ds.n_rows[0])
        q, qp, qm = self.q[:rows].copy(), self.qp[:rows].copy(), self.qm[:rows].copy()
        v, vp = self.v[:rows].copy(), self.vp[:rows].copy()
        DY.sweep(q, qp, qm, self.n, self.cost, self.blk, self.succ, self.cnt, self.nxt, v, vp,
                 rows, self.actions, self.SWEEPS, 1e-6)  # fmt: skip
        se = DY.standard_errors(
            q, self.n, self.cost, self.blk, self.succ, self.cnt, self.nxt, v, rows,
            self.actions, learner.config.min_tries, self.ERROR_PASSES,
        )  # fmt: skip
        self._decision = (steps, q, se * learner.config.z())
        return q, self._decision[2]

    def dense_actions(self, learner: Learner, space: StateSpace) -> np.ndarray:
        q, margin = self.decision_tables(learner)
        return DY.dyna_actions(
            self.ds.keys, self.ds.rows, q, self.n, margin, self.rules.keys, self.rules.rows,
            self.rule, self.ds.shift, self.rules.shift, space.masks.astype(np.int64),
            belt_digits(learner.n_parts, learner.tls), learner.n_parts, learner.bits,
        )  # fmt: skip

    def action(self, learner: Learner, mask: int, tls: np.ndarray) -> int:
        q, margin = self.decision_tables(learner)
        return int(DY.dyna_action(
            self.ds.keys, self.ds.rows, q, self.n, margin, self.rules.keys, self.rules.rows,
            self.rule, self.ds.shift, self.rules.shift, np.int64(mask), tls, learner.n_parts,
            learner.bits,
        ))  # fmt: skip

    def explored_states(self) -> list[int]:
        return [int(self.ds.n_rows[0])]

    def kernels(self, learner: Learner) -> tuple[Any, ...]:
        """The compiled kernels this engine's run calls."""
        return self.KERNELS


class DeferralEngine:
    """c agents' tables over ``[a, tl_i, U_i, W_i, N_i]`` and their rule tables (the arrays of
    :func:`learning.deferral.train_deferral`)."""

    #: The compiled kernels its run calls (training, strategy).
    KERNELS = (DF.train_deferral, DF.deferral_actions)

    def __init__(self, agents: int) -> None:
        self.agents = agents
        self.ds = DS(self.agents)
        self.rules = DS(self.agents)
        c, rows = self.agents, self.ds.capacity
        self.q = np.zeros((c, rows, 2))
        self.s2 = np.zeros((c, rows, 2))
        self.n = np.zeros((c, rows, 2), dtype=np.int64)
        self.rule = np.zeros((c, self.rules.capacity), dtype=np.int8)
        self._rates: tuple[float, np.ndarray] | None = None

    def _grow(self, max_cycles: int) -> None:
        margin = max_cycles + 2
        if (self.ds.n_rows + margin > self.q.shape[1]).any():
            self.ds.grow()
            size = self.ds.capacity
            self.q = grown(self.q, 1, size)
            self.s2 = grown(self.s2, 1, size)
            self.n = grown(self.n, 1, size)
        if (self.rules.n_rows + margin > self.rule.shape[1]).any():
            self.rules.grow()
            self.rule = grown(self.rule, 1, self.rules.capacity)

    def _rate_table(self, exponent: float) -> np.ndarray:
        """``k ** -exponent`` for ``k < 2**20`` (entry 0 is 1), made once per run (a batch
        would otherwise spend more on it than on its steps)."""
        made = self._rates
        if made is None or made[0] != exponent:
            k = np.arange(_RATE_TABLE, dtype=np.float64)
            k[0] = 1.0
            made = self._rates = (exponent, k**-exponent)
        return made[1]

    def run(self, learner: Learner, until: int) -> None:
        cfg = learner.config
        run = cost_run(learner)
        rates = self._rate_table(cfg.rate_exponent)
        c = learner.tls
        buf = np.zeros(((cfg.max_cycles + 1) * c, 3), dtype=np.int64)
        tbuf = np.zeros((cfg.max_cycles + 1) * c)
        steps, episodes = _limits(learner, until)
        schedule = K.ST_EPISODES if learner.unit == "episodes" else K.ST_STEPS
        while learner.stats[K.ST_STEPS] < steps and learner.stats[K.ST_EPISODES] < episodes:
            self._grow(cfg.max_cycles)
            DF.train_deferral(
                run, learner.rng, self.ds.keys, self.ds.rows, self.ds.n_rows, self.q, self.n,
                self.s2, self.rules.keys, self.rules.rows, self.rules.n_rows, self.rule,
                self.ds.shift, self.rules.shift, learner.stats, steps, episodes, schedule,
                learner.budget, cfg.epsilon_start, cfg.epsilon_final, cfg.decay_fraction, cfg.rate_exponent,
                rates, buf, tbuf, self.near(learner),
            )  # fmt: skip
        learner.episode = int(learner.stats[K.ST_EPISODES])

    @staticmethod
    def near(learner: Learner) -> int:
        """1 where agent i also sees the part that reaches its TL next (``N_i``, the part on
        TL i - 1): on a belt that moves one TL per decision (the paper's, and an indexed
        belt that waits for the robot). A belt that moves several TLs during one
        Pick&Place (continuous), the part below is not the one that comes next."""
        return int(learner.timing is None or learner.timing.one_tl_per_step)

    @classmethod
    def z(cls, learner: Learner) -> float:
        """The agents' ``z`` (:meth:`learning.config.LearnerConfig.z` for this belt): 1.5
        where they see ``N_i``, 0.25 on a belt that moves several TLs per Pick&Place,
        where the preferred action is a worse default and the agents see less (both chosen
        on seeds 101-110)."""
        return learner.config.z(bool(cls.near(learner)))

    @classmethod
    def check_keys(cls, learner: Learner) -> None:
        """Refuse a cell whose contexts do not fit a 63-bit key (``[a, tl_i, U_i, W_i]``
        take ``3n + bits`` bits, ``N_i`` ``bits`` more: at most 17 parts with ``N_i``)."""
        near = cls.near(learner)

        def need(n: int) -> int:
            return 3 * n + n.bit_length() * (1 + near)

        n = learner.n_parts
        if need(n) > 63:
            most = max(k for k in range(1, n) if need(k) <= 63)
            raise ConfigError(
                f"{n} parts: the c agents' contexts need {need(n)} bits, more than a key holds "
                f"(63); use at most {most} parts, or --agents single"
            )

    def _args(self, learner: Learner) -> tuple[
        np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
        np.ndarray, np.ndarray, np.ndarray, int, int,
    ]:  # fmt: skip
        return (self.ds.keys, self.ds.rows, self.q, self.n, self.s2, self.rules.keys,
                self.rules.rows, self.rule, self.ds.shift, self.rules.shift)  # fmt: skip

    def dense_actions(self, learner: Learner, space: StateSpace) -> np.ndarray:
        cfg = learner.config
        return DF.deferral_actions(
            *self._args(learner), space.masks.astype(np.int64),
            belt_digits(learner.n_parts, learner.tls), learner.n_parts, learner.bits,
            cfg.rate_exponent, self.z(learner), self.near(learner),
        )  # fmt: skip

    def action(self, learner: Learner, mask: int, tls: np.ndarray) -> int:
        cfg = learner.config
        return int(DF.deferral_action(
            *self._args(learner), np.int64(mask), tls, learner.n_parts, learner.bits,
            cfg.rate_exponent, self.z(learner), self.near(learner),
        ))  # fmt: skip

    def explored_states(self) -> list[int]:
        return [int(x) for x in self.ds.n_rows]

    def kernels(self, learner: Learner) -> tuple[Any, ...]:
        """The compiled kernels this engine's run calls."""
        return self.KERNELS


Engine = PaperEngine | DynaEngine | DeferralEngine


def compiled_kernels(learner: Learner) -> tuple[Any, ...]:
    """The compiled kernels a run of ``learner`` calls (what its first run compiles): its
    engine's training and strategy kernels and the exact evaluator of its objective."""
    from learning import exact, time_exact

    own = learner.engine.kernels(learner)
    return (*own, exact._iterate if learner.timing is None else time_exact._iterate_timed)


def create_engine(config: LearnerConfig, tls: int) -> Engine:
    """A fresh engine for ``config`` (its preset, learner and management)."""
    if config.preset == "paper":
        return PaperEngine.create(config, tls)
    if config.agents == "single":
        return DynaEngine(tls + 1)
    return DeferralEngine(tls)
