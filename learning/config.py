"""All hyper-parameters of a learning run in one typed, validated config."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Literal, TypedDict

from learning.model import DEFAULT_MAX_CYCLES, FORBIDDEN_REWARD
from sbc.kernel.errors import ConfigError


class _Episodes(TypedDict):
    single: dict[int, int]  # by c
    multi: int


#: Default episodes of the paper's learners (preset "paper"; benchmarks/bench_learning.py).
DEFAULT_EPISODES: _Episodes = {
    "single": {1: 100_000, 2: 300_000, 3: 1_000_000},
    "multi": 60_000,
}
#: Default budgets of the default learners (preset "sbc"), in environment steps: the
#: one agent plans on its model after every step, so it needs far fewer; c agents pass
#: a step down the belt one decision at a time, so the budget falls with c beyond 3.
#: Chosen on seeds 101-103 of the problem suite (benchmarks/suite.py), never on 1-10.
DEFAULT_STEPS = {"single": 10_000_000, "multi": 300_000_000}
#: One agent on the time objective: a continuous belt gives a (state, action) dozens of
#: successors, whose frequencies take more samples to settle (seeds 101-103 again).
SINGLE_TIME_STEPS = 15_000_000
#: Who learns from a step where no agent proposed Pick&Place (the kernel's codes).
NONE_STEP_CODES = {"all": 0, "nobody": 1, "last": 2, "random": 3}
NoneStep = Literal["nobody", "all", "last", "random"]
TieBreak = Literal["pick", "none"]
Objective = Literal["cycles", "time"]
Arbiter = Literal["index", "value"]
Management = Literal["defer", "index", "value"]
Preset = Literal["sbc", "paper"]
#: The two learners: one agent on the full state, or c agents and the management.
Agents = Literal["single", "multi"]
#: The management's arbitration codes of the paper's kernel (learning.kernel.ARB_*).
ARBITER_CODES = {"index": 0, "value": 1}
#: Fields only the paper's learners use (preset "paper"), with their defaults.
PAPER_ONLY = {"shared_q": False, "alpha": 0.5, "alpha_end": None, "alpha_decay_start": 0.5,
              "gamma": 0.95, "none_step": "nobody", "tie_break": "pick"}  # fmt: skip
#: Fields only the default learners use (preset "sbc"), with their defaults.
SBC_ONLY = {"steps": None, "bonus": 10.0, "evidence_z": None, "rate_exponent": 0.7,
            "min_tries": 8}  # fmt: skip

#: Most cycles of one episode (``max_cycles``; sbc learn --max-cycles).
MAX_EPISODE_CYCLES = 10**7

#: Single agent beyond the table above: a state space (n + 1) times larger per TL.
_SINGLE_BEYOND = 3_000_000


@dataclass(frozen=True)
class LearnerConfig:
    """Every hyper-parameter of a learning run, of both presets.

    ``preset="sbc"`` (default): the learners that reach the optimum -- one agent that
    plans on the model it learns (:mod:`learning.dyna`), or c agents that learn when to
    let a part pass (:mod:`learning.deferral`); both minimise the expected cycles (or
    seconds) themselves. ``preset="paper"``: the paper's Q-learning (formula (3), reward
    1 on completion discounted by ``gamma``) with its management (``management`` index
    or value), kept to reproduce the paper's figures; its hyper-parameters are the
    fields marked *paper* below (:data:`PAPER_ONLY`), those marked *sbc* belong to the
    default learners (:data:`SBC_ONLY`); setting one for the other preset is refused.

    Attributes:
        agents: ``"single"`` (one agent, full state) or ``"multi"`` (c agents + management).
        shared_q: *paper*, multi-agent: the identical agents share one Q-matrix.
        episodes: Training episodes; None: the preset's default (*paper*:
            ``DEFAULT_EPISODES``; *sbc*: the budget is ``steps``). An explicit number
            also sets the budget of the default learners.
        alpha: *paper*: learning rate of formula (3), constant until ``alpha_decay_start``.
        alpha_end: Learning rate at the last episode, reached by a linear decay from
            ``alpha_decay_start`` on; None means ``alpha / 10``. Averaging the noisy
            targets at the end stops a constant rate from leaving the greedy strategy on a
            coin toss between near-equal actions (README, "Learning rate").
        alpha_decay_start: Fraction of the episodes after which the learning rate decays
            (1 keeps ``alpha`` constant).
        gamma: *paper*: discount factor.
        epsilon_start: Exploration rate at the start (epsilon-greedy; the paper's
            learners and the c agents of preset sbc).
        epsilon_end: Exploration rate after the decay; None: 0.02 (paper), 0.1 (sbc).
        exploration_fraction: Fraction of the run over which epsilon decays linearly;
            None: 0.1 (paper), 0.3 (sbc).
        max_cycles: Cycle cap that truncates an episode.
        forbidden_reward: Finite stand-in for the paper's -inf (explicit terminal update).
        seed: The one seed every random draw of training derives from.
        none_step: Multi-agent: who learns from a step in which no agent proposed
            Pick&Place and None was forwarded. ``"nobody"`` (default): every agent gets
            the empty reward, as the paper's "only one agent is active in each iteration
            step" says; ``"all"``: every agent, each from its own reduced next state;
            ``"last"``: agent c; ``"random"``: one agent drawn at random.
        tie_break: Multi-agent: what an agent proposes when its two Q-values are equal.
            ``"pick"`` (default): Pick&Place, the management's preference (criterion 1),
            provided it has ever tried Pick&Place in that state; ``"none"``: None.
        eval_episodes: Episodes of a sampled evaluation (exact evaluation needs none).
        eval_seed: Seed of the sampled evaluation episodes.
        curve_points: Learning-curve points (each an exact evaluation), spaced
            geometrically over the run.
        objective: ``"cycles"`` (default, the paper): expected control cycles per module,
            reward 1 on completion discounted by ``gamma`` per cycle. ``"time"``: expected
            seconds per module on the time-aware model of a cell layout (a semi-MDP,
            :mod:`sbc.kernel.smdp`); every step's target is discounted by ``gamma`` to the power
            of its duration in belt cycles, so ``gamma`` keeps its meaning per belt cycle.
        management: Multi-agent: ``"defer"`` (*sbc*, its default): the highest TL is
            asked first and an agent may let its part pass to the lower TLs.
            ``"index"`` (*paper*): the highest proposing TL wins (the paper);
            ``"value"`` (*paper*): the proposal with the highest Q(Pick&Place) wins.
            None: ``"defer"`` for preset sbc; for preset paper ``"index"`` with the
            cycles objective and ``"value"`` with the time objective (:attr:`arbiter`).
        preset: ``"sbc"`` (default) or ``"paper"`` (see above).
        steps: *sbc*: training budget in environment steps; None:
            ``DEFAULT_STEPS`` (for c agents divided by c / 3 beyond three TLs; one
            agent on the time objective: ``SINGLE_TIME_STEPS``).
        bonus: *sbc*, one agent: exploration bonus ``bonus / sqrt(tries)`` in units of
            a None's cost (one cycle, or one belt cycle of seconds).
        evidence_z: *sbc*: how many standard errors an action must be better by to
            replace the management's preferred one (:mod:`learning.costs`); None: 3
            (one agent, cycles), 1 (one agent, time), 1.5 (c agents on a belt that moves
            one TL per decision: cycles, or an indexed belt), 0.25 (c agents on a belt
            that moves several TLs during a Pick&Place).
        rate_exponent: *sbc*, c agents: each estimate is a running mean with step size
            ``tries ** -rate_exponent``.
        min_tries: *sbc*, one agent: an estimate from fewer tries is no evidence.
    """

    agents: Agents = "single"
    shared_q: bool = False
    episodes: int | None = None
    alpha: float = 0.5
    alpha_end: float | None = None
    alpha_decay_start: float = 0.5
    gamma: float = 0.95
    epsilon_start: float = 1.0
    epsilon_end: float | None = None
    exploration_fraction: float | None = None
    max_cycles: int = DEFAULT_MAX_CYCLES
    forbidden_reward: float = FORBIDDEN_REWARD
    seed: int = 1
    none_step: NoneStep = "nobody"
    tie_break: TieBreak = "pick"
    eval_episodes: int = 5000
    eval_seed: int = 12345
    curve_points: int = 12
    objective: Objective = "cycles"
    management: Management | None = None
    preset: Preset = "sbc"
    steps: int | None = None
    bonus: float = 10.0
    evidence_z: float | None = None
    rate_exponent: float = 0.7
    min_tries: int = 8

    def __post_init__(self) -> None:
        if self.agents not in ("single", "multi"):
            raise ConfigError(f"agents: expected 'single' or 'multi', got {self.agents!r}")
        if self.preset not in ("sbc", "paper"):
            raise ConfigError(f"preset: expected 'sbc' or 'paper', got {self.preset!r}")
        own, other = (SBC_ONLY, PAPER_ONLY) if self.preset == "sbc" else (PAPER_ONLY, SBC_ONLY)
        for name, default in other.items():
            if getattr(self, name) != default:
                raise ConfigError(
                    f"{name}: only for preset {'paper' if self.preset == 'sbc' else 'sbc'!r} "
                    f"(this run uses preset {self.preset!r})"
                )
        if self.preset == "sbc" and self.management in ("index", "value"):
            raise ConfigError(
                f"management {self.management!r}: the paper's scheme; it needs preset 'paper'"
            )
        if self.preset == "paper" and self.management == "defer":
            raise ConfigError("management 'defer': only for preset 'sbc'")
        if self.steps is not None and (type(self.steps) is not int or self.steps < 1):
            raise ConfigError(f"steps: expected a positive integer, got {self.steps!r}")
        if self.steps is not None and self.episodes is not None:
            raise ConfigError("steps and episodes: give one budget, not both")
        for name in ("bonus", "rate_exponent") + (
            ("evidence_z",) if self.evidence_z is not None else ()
        ):
            v = getattr(self, name)
            if type(v) not in (int, float) or not math.isfinite(v) or v < 0:
                raise ConfigError(f"{name}: expected a finite number >= 0, got {v!r}")
        if not 0 < self.rate_exponent <= 1:
            raise ConfigError(f"rate_exponent: expected 0 < value <= 1, got {self.rate_exponent!r}")
        if type(self.min_tries) is not int or self.min_tries < 1:
            raise ConfigError(f"min_tries: expected a positive integer, got {self.min_tries!r}")
        if self.shared_q and self.agents != "multi":
            raise ConfigError("shared_q: only meaningful with agents = 'multi'")
        if self.episodes is not None and (type(self.episodes) is not int or self.episodes < 1):
            raise ConfigError(f"episodes: expected a positive integer, got {self.episodes!r}")
        for name in ("seed", "eval_seed"):
            v = getattr(self, name)
            if type(v) is not int or v < 0:
                raise ConfigError(f"{name}: expected a non-negative integer, got {v!r}")
        for name in ("alpha", "gamma", "epsilon_start", "epsilon_final", "decay_fraction",
                     "forbidden_reward", "alpha_decay_start"):  # fmt: skip
            v = getattr(self, name)
            if type(v) not in (int, float) or not math.isfinite(v):
                raise ConfigError(f"{name}: expected a finite number, got {v!r}")
        if self.alpha_end is not None and (
            type(self.alpha_end) not in (int, float) or not 0 < self.alpha_end <= self.alpha
        ):
            raise ConfigError(f"alpha_end: expected 0 < alpha_end <= alpha, got {self.alpha_end!r}")
        checks = {
            "alpha": 0 < self.alpha <= 1,
            "gamma": 0 < self.gamma <= 1,
            "epsilon_start": 0 <= self.epsilon_start <= 1,
            "epsilon_end": 0 <= self.epsilon_final <= self.epsilon_start,
            "exploration_fraction": 0 <= self.decay_fraction <= 1,
            "alpha_decay_start": 0 <= self.alpha_decay_start <= 1,
            "forbidden_reward": self.forbidden_reward < 0,
        }
        for name, ok in checks.items():
            if not ok:
                value = {"epsilon_end": self.epsilon_final,
                         "exploration_fraction": self.decay_fraction}.get(name, getattr(self, name))  # fmt: skip
                raise ConfigError(f"{name}: value {value!r} is out of range")
        if self.management is not None and self.agents != "multi":
            raise ConfigError("management: only meaningful with agents = 'multi'")
        for name, allowed in (("none_step", NONE_STEP_CODES), ("tie_break", ("pick", "none")),
                              ("objective", ("cycles", "time")),
                              ("management", (None, "defer", *ARBITER_CODES))):  # fmt: skip
            if getattr(self, name) not in allowed:
                raise ConfigError(
                    f"{name}: expected one of {', '.join(map(repr, allowed))}, "
                    f"got {getattr(self, name)!r}"
                )
        for name in ("max_cycles", "eval_episodes", "curve_points"):
            v = getattr(self, name)
            if type(v) is not int or v < 1:
                raise ConfigError(f"{name}: expected a positive integer, got {v!r}")
        if self.max_cycles > MAX_EPISODE_CYCLES:  # the compiled kernels count in int64
            raise ConfigError(
                f"max_cycles: expected an integer in 1..{MAX_EPISODE_CYCLES:,}, "
                f"got {self.max_cycles}"
            )

    def resolved_episodes(self, tls: int) -> int:
        """The episodes to train: explicit, or the paper's default for this learner and c."""
        if self.episodes is not None:
            return self.episodes
        if self.agents == "multi":
            return int(DEFAULT_EPISODES["multi"])
        return int(DEFAULT_EPISODES["single"].get(tls, _SINGLE_BEYOND))

    @property
    def budget_unit(self) -> Literal["episodes", "steps"]:
        """What the budget counts: the paper's learners and an explicit ``episodes``
        count episodes, the default learners environment steps."""
        return "episodes" if self.preset == "paper" or self.episodes is not None else "steps"

    def budget(self, tls: int) -> int:
        """The run's budget in :attr:`budget_unit`."""
        if self.budget_unit == "episodes":
            return self.resolved_episodes(tls)
        if self.steps is not None:
            return self.steps
        if self.agents == "multi":
            return int(DEFAULT_STEPS["multi"] // max(3, tls))
        if self.objective == "time":
            return SINGLE_TIME_STEPS
        return int(DEFAULT_STEPS["single"])

    @property
    def epsilon_final(self) -> float:
        """``epsilon_end`` or the preset's default."""
        if self.epsilon_end is not None:
            return self.epsilon_end
        return 0.02 if self.preset == "paper" else 0.1

    @property
    def decay_fraction(self) -> float:
        """``exploration_fraction`` or the preset's default."""
        if self.exploration_fraction is not None:
            return self.exploration_fraction
        return 0.1 if self.preset == "paper" else 0.3

    def z(self, one_tl_per_step: bool = True) -> float:
        """``evidence_z`` or the default learner's (see the attribute); c agents' default
        depends on whether the belt moves one TL per step
        (:attr:`sbc.kernel.timing.CellTiming.one_tl_per_step`, always on cycles)."""
        if self.evidence_z is not None:
            return float(self.evidence_z)
        if self.agents == "multi":
            return 1.5 if one_tl_per_step else 0.25
        return 1.0 if self.objective == "time" else 3.0

    @property
    def arbiter(self) -> str:
        """The management in effect (``management`` or its default)."""
        if self.management is not None:
            return self.management
        if self.preset == "sbc":
            return "defer"
        return "value" if self.objective == "time" else "index"

    @property
    def final_alpha(self) -> float:
        """The learning rate at the last episode."""
        return self.alpha / 10 if self.alpha_end is None else self.alpha_end

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (recorded in control-model files and checkpoints).

        Preset paper: the paper's fields with every default resolved, and without the
        fields added since (``objective`` cycles and ``management`` None left out too),
        so that a control model of the paper's learner is byte for byte the file it was
        before they existed. Preset sbc: the fields its learners use.
        """
        d = asdict(self)
        d["epsilon_end"], d["exploration_fraction"] = self.epsilon_final, self.decay_fraction
        if self.preset == "paper":
            for name in (*SBC_ONLY, "preset"):
                del d[name]
            if self.objective == "cycles" and self.management is None:
                del d["objective"], d["management"]
            return d
        for name in PAPER_ONLY:
            del d[name]
        return d

    @staticmethod
    def from_dict(data: dict[str, Any]) -> LearnerConfig:
        """Inverse of :meth:`to_dict` (a record without ``preset`` is the paper's).

        Raises:
            ConfigError: for unknown fields or invalid values.
        """
        fields = dict(data)
        fields.setdefault("preset", "paper")
        known = set(LearnerConfig.__dataclass_fields__)
        unknown = sorted(set(fields) - known)
        if unknown:
            raise ConfigError(f"learner config: unknown field {unknown[0]!r}")
        return LearnerConfig(**fields)
