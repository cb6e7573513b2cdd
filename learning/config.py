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
#: Single agent beyond the table above: a state space (n + 1) times larger per TL.
_SINGLE_BEYOND = 3_000_000


@dataclass(frozen=True)
class LearnerConfig:
    """Hyper-parameters of Q-learning (formula (3)) and its exploration schedule.

    Attributes:
        agents: ``"single"`` (one agent, full state) or ``"multi"`` (c agents + management).
        shared_q: Multi-agent only: the identical agents share one Q-matrix.
        episodes: Training episodes; None picks ``DEFAULT_EPISODES[agents]`` scaled by c.
        alpha: Learning rate at episode 0.
        alpha_end: Learning rate after the decay (same linear schedule as epsilon); None
            keeps ``alpha`` constant (the default: it learned fastest in our runs).
        gamma: Discount factor.
        epsilon_start: Exploration rate at episode 0 (epsilon-greedy).
        epsilon_end: Exploration rate after the decay.
        exploration_fraction: Fraction of the episodes over which epsilon decays linearly.
        max_cycles: Cycle cap that truncates an episode.
        forbidden_reward: Finite stand-in for the paper's -inf (explicit terminal update).
        seed: The one seed every random draw of training derives from.
        eval_episodes: Episodes of the final greedy evaluation.
        curve_eval_episodes: Episodes per learning-curve evaluation (cheaper, so that the
            curve never costs more than the training it watches).
        eval_seed: Seed of the evaluation episodes (common to all points of a curve).
        curve_points: Number of learning-curve evaluations during training.
    """

    agents: Literal["single", "multi"] = "single"
    shared_q: bool = False
    episodes: int | None = None
    alpha: float = 0.5
    alpha_end: float | None = None
    gamma: float = 0.95
    epsilon_start: float = 1.0
    epsilon_end: float = 0.02
    exploration_fraction: float = 0.1
    max_cycles: int = DEFAULT_MAX_CYCLES
    forbidden_reward: float = FORBIDDEN_REWARD
    seed: int = 1
    eval_episodes: int = 5000
    curve_eval_episodes: int = 1000
    eval_seed: int = 12345
    curve_points: int = 40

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
                     "forbidden_reward"):  # fmt: skip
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
            "forbidden_reward": self.forbidden_reward < 0,
        }
        for name, ok in checks.items():
            if not ok:
                raise ConfigError(f"{name}: value {getattr(self, name)!r} is out of range")
        for name in ("max_cycles", "eval_episodes", "curve_eval_episodes", "curve_points"):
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
    def final_alpha(self) -> float:
        """The learning rate at the end of the decay."""
        return self.alpha if self.alpha_end is None else self.alpha_end

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (recorded in control-model files)."""
        return asdict(self)
