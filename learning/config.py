"""All hyper-parameters of a learning run in one typed, validated config."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Literal

from learning.model import DEFAULT_MAX_CYCLES, FORBIDDEN_REWARD
from sbc.errors import ConfigError

#: Default episodes per learner, chosen so that the defaults meet the acceptance bars
#: (measured by benchmarks/bench_learning.py; see README).
DEFAULT_EPISODES = {"single": {1: 100_000, 2: 300_000, 3: 1_000_000}, "multi": 60_000}
#: Who learns from a step where no agent proposed Pick&Place (the kernel's codes).
NONE_STEP_CODES = {"all": 0, "nobody": 1, "last": 2, "random": 3}
NoneStep = Literal["nobody", "all", "last", "random"]
TieBreak = Literal["pick", "none"]
Objective = Literal["cycles", "time"]
Arbiter = Literal["index", "value"]
#: The management's arbitration codes of the kernel (learning.kernel.ARB_*).
ARBITER_CODES = {"index": 0, "value": 1}

#: Single agent beyond the table above: a state space (n + 1) times larger per TL.
_SINGLE_BEYOND = 3_000_000


@dataclass(frozen=True)
class LearnerConfig:
    """Hyper-parameters of Q-learning (formula (3)) and its exploration schedule.

    Attributes:
        agents: ``"single"`` (one agent, full state) or ``"multi"`` (c agents + management).
        shared_q: Multi-agent only: the identical agents share one Q-matrix.
        episodes: Training episodes; None picks ``DEFAULT_EPISODES[agents]`` scaled by c.
        alpha: Learning rate of formula (3), constant until ``alpha_decay_start``.
        alpha_end: Learning rate at the last episode, reached by a linear decay from
            ``alpha_decay_start`` on; None means ``alpha / 10``. Averaging the noisy
            targets at the end stops a constant rate from leaving the greedy strategy on a
            coin toss between near-equal actions (README, "Learning rate").
        alpha_decay_start: Fraction of the episodes after which the learning rate decays
            (1 keeps ``alpha`` constant).
        gamma: Discount factor.
        epsilon_start: Exploration rate at episode 0 (epsilon-greedy).
        epsilon_end: Exploration rate after the decay.
        exploration_fraction: Fraction of the episodes over which epsilon decays linearly.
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
            :mod:`sbc.smdp`); every step's target is discounted by ``gamma`` to the power
            of its duration in belt cycles, so ``gamma`` keeps its meaning per belt cycle.
        management: Multi-agent: how the management chooses among several Pick&Place
            proposals. ``"index"``: the highest TL wins (the paper); ``"value"``: the
            proposal with the highest Q(Pick&Place) wins (ties to the higher TL). None
            (default) means ``"index"`` for the cycles objective and ``"value"`` for
            the time objective (see :attr:`arbiter` and README, "Production-aware
            control": the index rule cannot express "take the nearer copy of a part").
    """

    agents: Literal["single", "multi"] = "single"
    shared_q: bool = False
    episodes: int | None = None
    alpha: float = 0.5
    alpha_end: float | None = None
    alpha_decay_start: float = 0.5
    gamma: float = 0.95
    epsilon_start: float = 1.0
    epsilon_end: float = 0.02
    exploration_fraction: float = 0.1
    max_cycles: int = DEFAULT_MAX_CYCLES
    forbidden_reward: float = FORBIDDEN_REWARD
    seed: int = 1
    none_step: NoneStep = "nobody"
    tie_break: TieBreak = "pick"
    eval_episodes: int = 5000
    eval_seed: int = 12345
    curve_points: int = 12
    objective: Objective = "cycles"
    management: Arbiter | None = None

    def __post_init__(self) -> None:
        if self.agents not in ("single", "multi"):
            raise ConfigError(f"agents: expected 'single' or 'multi', got {self.agents!r}")
        if self.shared_q and self.agents != "multi":
            raise ConfigError("shared_q: only meaningful with agents = 'multi'")
        if self.episodes is not None and (type(self.episodes) is not int or self.episodes < 1):
            raise ConfigError(f"episodes: expected a positive integer, got {self.episodes!r}")
        for name in ("seed", "eval_seed"):
            v = getattr(self, name)
            if type(v) is not int or v < 0:
                raise ConfigError(f"{name}: expected a non-negative integer, got {v!r}")
        for name in ("alpha", "gamma", "epsilon_start", "epsilon_end", "exploration_fraction",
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
            "epsilon_end": 0 <= self.epsilon_end <= self.epsilon_start,
            "exploration_fraction": 0 <= self.exploration_fraction <= 1,
            "alpha_decay_start": 0 <= self.alpha_decay_start <= 1,
            "forbidden_reward": self.forbidden_reward < 0,
        }
        for name, ok in checks.items():
            if not ok:
                raise ConfigError(f"{name}: value {getattr(self, name)!r} is out of range")
        if self.management is not None and self.agents != "multi":
            raise ConfigError("management: only meaningful with agents = 'multi'")
        for name, allowed in (("none_step", NONE_STEP_CODES), ("tie_break", ("pick", "none")),
                              ("objective", ("cycles", "time")),
                              ("management", (None, *ARBITER_CODES))):  # fmt: skip
            if getattr(self, name) not in allowed:
                raise ConfigError(
                    f"{name}: expected one of {', '.join(map(repr, allowed))}, "
                    f"got {getattr(self, name)!r}"
                )
        for name in ("max_cycles", "eval_episodes", "curve_points"):
            v = getattr(self, name)
            if type(v) is not int or v < 1:
                raise ConfigError(f"{name}: expected a positive integer, got {v!r}")

    def resolved_episodes(self, tls: int) -> int:
        """The episodes to train: explicit, or the default for this learner and c."""
        if self.episodes is not None:
            return self.episodes
        if self.agents == "multi":
            return int(DEFAULT_EPISODES["multi"])
        return int(DEFAULT_EPISODES["single"].get(tls, _SINGLE_BEYOND))

    @property
    def arbiter(self) -> str:
        """The management's arbitration in effect (``management`` or its default)."""
        if self.management is not None:
            return self.management
        return "value" if self.objective == "time" else "index"

    @property
    def final_alpha(self) -> float:
        """The learning rate at the last episode."""
        return self.alpha / 10 if self.alpha_end is None else self.alpha_end

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (recorded in control-model files).

        The paper's defaults of the fields added for the time objective (``objective``
        cycles, ``management`` None) are left out, so that a control model of the
        paper's model is byte for byte the file it was before they existed.
        """
        d = asdict(self)
        if self.objective == "cycles" and self.management is None:
            del d["objective"], d["management"]
        return d
