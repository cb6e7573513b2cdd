"""Q-learning against the line itself, through its Gymnasium environment.

Where the line has no closed-form T (Poisson arrivals through a finite buffer, a
replayed trace, robot times planned from where the robot really is), a strategy can
only be learned by running the line. :func:`train_on_line` does that with the learners
of :mod:`learning.kernel`, written out in Python over
:class:`learning.line_env.AssemblyLineEnv` (each step is a run of the discrete-event
model, far slower than the compiled kernel, so budgets are smaller):

- the same semi-MDP targets as the kernel's time objective: a step of ``seconds`` is
  discounted by ``gamma ** (seconds / belt cycle)`` (``info["seconds"]``), completing
  the module is worth 1 so discounted, a forbidden action ``forbidden_reward``;
- the same schedules (:class:`learning.config.LearnerConfig`: linear epsilon decay,
  constant then linearly decaying learning rate);
- one agent over the full state, or c agents with the management (``management``:
  ``"value"``, the time objective's default, or ``"index"``; None steps teach nobody,
  an agent whose Q-values tie proposes Pick&Place if it has tried it).

Seeding: the line is seeded once with ``config.seed`` (then run module after module),
the learner's own draws (exploration, ties) come from a child stream of the same seed.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from learning.config import LearnerConfig
from learning.line_env import AssemblyLineEnv
from sbc.kernel.errors import ConfigError
from sbc.kernel.mdp import state_space


def _schedule(ep: float, start: float, end: float, episodes: float) -> float:
    """Linear from ``start`` (episode 0) to ``end`` (after ``episodes``), then ``end``."""
    if episodes <= 0:
        return end
    return max(end, start - (start - end) * ep / episodes)


@dataclass
class LineLearned:
    """The outcome of learning on the line.

    Attributes:
        actions: The derived greedy strategy's action in every dense state.
        episodes: Modules (episodes) trained.
        steps: Decisions taken.
        simulated_hours: Line time the training took (every line it ran, summed).
    """

    actions: np.ndarray
    episodes: int
    steps: int
    simulated_hours: float


class _Tables:
    """Q-values and update counts over dense indices: full states (one agent) or the
    agents' reduced states ``mask index * (n + 1) + part``."""

    def __init__(self, env: AssemblyLineEnv, multi: bool, shared: bool) -> None:
        self.space = state_space(env.product, env.model.tls)
        self.n, self.c = env.model.n_parts, env.model.tls
        self.mask_index = {int(m): i for i, m in enumerate(self.space.masks)}
        if multi:
            tables = 1 if shared else self.c
            shape = (tables, len(self.space.masks) * (self.n + 1), 2)
        else:
            shape = (1, self.space.size, self.c + 1)
        self.q = np.zeros(shape)
        self.visits = np.zeros(shape, dtype=np.int64)

    def split(self, state: tuple[int, ...]) -> tuple[int, tuple[int, ...]]:
        mask = sum(1 << p for p in range(self.n) if state[p])
        return self.mask_index[mask], tuple(state[self.n :])

    def full(self, state: tuple[int, ...]) -> int:
        mi, belt = self.split(state)
        m = self.n + 1
        return mi * self.space.belts + sum(p * m**k for k, p in enumerate(belt))

    def agents(self, state: tuple[int, ...]) -> list[int]:
        mi, belt = self.split(state)
        return [mi * (self.n + 1) + p for p in belt]


def train_on_line(
    env: AssemblyLineEnv,
    config: LearnerConfig,
    progress: Callable[[int], None] | None = None,
) -> LineLearned:
    """Learn a strategy for seconds per module on the line of ``env`` (module doc).

    Raises:
        ConfigError: for a config that is not the time objective or asks for no episodes.
    """
    if config.objective != "time":
        raise ConfigError("learning on the line: the objective is seconds (objective 'time')")
    if config.preset != "paper":
        raise ConfigError("learning on the line: the paper's Q-learning (preset 'paper')")
    episodes = config.episodes
    if episodes is None:
        raise ConfigError("learning on the line: give the episodes (modules) to train")
    multi = config.agents == "multi"
    value = config.arbiter == "value"
    tab = _Tables(env, multi, config.shared_q)
    rng = np.random.default_rng(np.random.SeedSequence(config.seed).spawn(2)[1])
    cycle = float(env.timing.belt.cycle_s)
    eps_episodes = config.decay_fraction * episodes
    a_start = config.alpha_decay_start * episodes
    a_len = (1.0 - config.alpha_decay_start) * episodes
    steps, simulated = 0, 0.0
    q, visits, c = tab.q, tab.visits, tab.c
    obs, _ = env.reset(seed=config.seed)
    for ep in range(episodes):
        if ep:
            obs, _ = env.reset()
        eps = _schedule(ep, config.epsilon_start, config.epsilon_final, eps_episodes)
        alpha = (
            config.alpha
            if ep < a_start
            else _schedule(ep - a_start, config.alpha, config.final_alpha, a_len)
        )
        state = tuple(int(v) for v in obs[: tab.n + c])
        while True:
            if multi:
                rows = tab.agents(state)
                props = [_choose(q, 0 if config.shared_q else i, rows[i], 2, eps, rng)
                         for i in range(c)]  # fmt: skip
                sel = _select(q, rows, props, value, config.shared_q)
                action = sel + 1 if sel >= 0 else 0
                t, row, col = (0 if config.shared_q else sel), (rows[sel] if sel >= 0 else 0), 1
            else:
                row = tab.full(state)
                action = _choose(q, 0, row, c + 1, eps, rng)
                t, col, sel = 0, action, 0
            obs, _, terminated, truncated, info = env.step(action)
            steps += 1
            simulated += info["seconds"]
            learns = sel >= 0  # multi: None steps teach nobody
            if info["forbidden"]:
                if learns:
                    _learn(q, visits, t, row, col, config.forbidden_reward, alpha)
                break
            g = config.gamma ** (info["seconds"] / cycle)
            if terminated:
                if learns:
                    _learn(q, visits, t, row, col, g, alpha)
                break
            state = tuple(int(v) for v in obs[: tab.n + c])
            if learns:
                if multi:
                    nrows = tab.agents(state)
                    tables = [0 if config.shared_q else i for i in range(c)]
                    if value:
                        best = max(float(q[tables[i], nrows[i]].max()) for i in range(c))
                    else:
                        best = float(q[t, nrows[sel]].max())
                else:
                    best = float(q[0, tab.full(state)].max())
                _learn(q, visits, t, row, col, g * best, alpha)
            if truncated:
                break
        if progress is not None:
            progress(1)
    return LineLearned(_dense_policy(tab, multi, value, config), episodes, steps, simulated / 3600)


def _choose(q: np.ndarray, t: int, row: int, k: int, eps: float, rng: np.random.Generator) -> int:
    """Epsilon-greedy with greedy ties broken at random (as the kernel does)."""
    if rng.random() < eps:
        return int(rng.integers(k))
    vals = q[t, row].tolist()
    top = max(vals)
    best = [a for a, v in enumerate(vals) if v == top]
    return best[0] if len(best) == 1 else best[int(rng.integers(len(best)))]


def _select(q: np.ndarray, rows: list[int], props: list[int], value: bool, shared: bool) -> int:
    """The management: the highest proposing TL, or the highest Q(Pick&Place)."""
    sel, best = -1, 0.0
    for i, p in enumerate(props):
        if p != 1:
            continue
        v = q[0 if shared else i, rows[i], 1]
        if not value or sel < 0 or v >= best:
            sel, best = i, v
    return sel


def _learn(q: np.ndarray, visits: np.ndarray, t: int, row: int, col: int, target: float,
           alpha: float) -> None:  # fmt: skip
    visits[t, row, col] += 1
    q[t, row, col] += alpha * (target - q[t, row, col])


def _dense_policy(tab: _Tables, multi: bool, value: bool, config: LearnerConfig) -> np.ndarray:
    """The derived greedy strategy in every dense state (the kernel's derivation rules)."""
    space, n, c = tab.space, tab.n, tab.c
    idx = np.arange(space.size)
    if not multi:
        q = tab.q[0]
        tried = tab.visits[0].sum(axis=1) > 0
        # ties to the lowest action (None first); an unexplored state gets None
        return np.where(tried, np.argmax(q, axis=1), 0).astype(np.int64)
    mi = idx // space.belts
    digits = space.digits(idx)
    act = np.zeros(space.size, dtype=np.int64)
    best = np.full(space.size, -np.inf)
    for i in range(c - 1, -1, -1):
        t = 0 if config.shared_q else i
        rows = mi * (n + 1) + digits[:, i]
        q0, q1 = tab.q[t, rows, 0], tab.q[t, rows, 1]
        tie = config.tie_break == "pick"
        proposes = (q1 > q0) | (tie & (q1 == q0) & (tab.visits[t, rows, 1] > 0))
        # from TL c down: the first proposal, or (value) a strictly higher Q(Pick&Place)
        better = (act == 0) | (q1 > best) if value else act == 0
        take = proposes & better
        act = np.where(take, i + 1, act)
        best = np.where(take, q1, best)
    return act
