"""The study grid: which products, belts, learners and seeds, with budgets and caps.

A grid is plain data. :func:`plan` expands it into tasks — one exact solve per (family,
n, c) cell and one trial per (cell, learner, seed) — and into *skipped* records for the
cells that are not run, each with its reason, so that a report never silently drops a
cell. Every task is a JSON-able dict; a task's outcome is a pure function of it (up to
the measured seconds).

Caps (why they exist):

- The exact optimum (the convergence criterion needs it) is value iteration over all
  ``F * (n+1)^c`` states; beyond ``max_solver_states`` memory and time explode
  (module n = 16, c = 5: 45 M states), so the whole cell is skipped.
- One agent over the full state learns a table of ``F * (n+1)^c`` rows; beyond
  ``max_single_states`` or ``max_single_tls`` its episode budget would be hours.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from functools import lru_cache
from typing import Any

from learning.counting import (
    count_agent_states,
    count_states,
    deferral_agent_states,
    feasible_masks,
)
from learning.families import FAMILIES, make_family
from sbc.kernel.errors import ConfigError

#: Learner names of the study: the paper's one agent, its c agents with management and
#: the same sharing Q; then SBC's default learners (preset ``"sbc"``): one agent planning
#: on the model it learns, and c agents that learn when to let a part pass.
LEARNERS = ("single", "multi", "multi-shared", "sbc-single", "sbc-multi")

#: The paper's learners (the quick grid's).
PAPER_LEARNERS = ("single", "multi", "multi-shared")

#: The learners whose table is over full states ``F (n+1)^c`` (capped like the paper's).
FULL_STATE = ("single", "sbc-single")

#: The paper's module size, where its figures apply.
PAPER_N = 8


@dataclass(frozen=True)
class StudyGrid:
    """A complexity-study grid.

    Attributes:
        name: ``"quick"`` or ``"full"`` (recorded in the results).
        parts: Family name -> the part counts n to run.
        tls: Belt sizes c.
        learners: A subset of :data:`LEARNERS`.
        seeds: Trial seeds; the training and evaluation draws of a trial derive from it.
        epsilon: Constant exploration rate. Constant, not decaying, so that a trial's
            training draws do not depend on its budget: a run stopped at episode e is
            the prefix of every longer run, and episodes-to-criterion is a property of
            the learner, not of the budget we chose.
        alpha: Learning rate (constant, like epsilon).
        gamma: Discount factor.
        tolerance: Criterion: exact success probability 1 and exact mean cycles <=
            optimum * (1 + tolerance).
        first_checkpoint: Episodes at the first criterion check.
        checkpoint_ratio: Checkpoints grow geometrically by this factor (relative
            resolution of episodes-to-criterion; evaluation cost stays logarithmic).
        episodes_per_state: Budget = this * rows of all the learner's tables ...
        min_episodes: ... but at least this ...
        max_episodes: ... and at most this.
        max_solver_states: Skip a cell whose exact optimum needs more states than this.
        max_single_states: Skip the single agent when the environment has more states.
        max_single_tls: Skip the single agent for c above this.
        max_cycles: Cycle cap of an episode.
    """

    name: str
    parts: dict[str, tuple[int, ...]]
    tls: tuple[int, ...] = (1, 2, 3, 4, 5)
    learners: tuple[str, ...] = LEARNERS
    seeds: tuple[int, ...] = (1, 2, 3)
    epsilon: float = 0.02
    alpha: float = 0.5
    gamma: float = 0.95
    tolerance: float = 0.10
    first_checkpoint: int = 10
    checkpoint_ratio: float = 2**0.25
    episodes_per_state: int = 1000
    min_episodes: int = 50_000
    max_episodes: int = 2_000_000
    max_solver_states: int = 20_000_000
    max_single_states: int = 300_000
    max_single_tls: int = 3
    max_cycles: int = 1000

    def __post_init__(self) -> None:
        for fam, ns in self.parts.items():
            if fam not in FAMILIES:
                raise ConfigError(f"study: unknown product family {fam!r}")
            for n in ns:
                make_family(fam, n)  # validates n
        for c in self.tls:
            if type(c) is not int or not 1 <= c <= 8:
                raise ConfigError(f"study: tls must be integers in 1..8, got {c!r}")
        for learner in self.learners:
            if learner not in LEARNERS:
                raise ConfigError(f"study: unknown learner {learner!r} (known: {LEARNERS})")
        if not self.seeds or any(type(s) is not int or s < 0 for s in self.seeds):
            raise ConfigError(f"study: seeds must be non-negative integers, got {self.seeds!r}")
        if not 0 < self.epsilon <= 1:
            raise ConfigError(f"study: epsilon must be in (0, 1], got {self.epsilon}")
        if self.checkpoint_ratio <= 1:
            raise ConfigError("study: checkpoint_ratio must be > 1")
        if not 1 <= self.min_episodes <= self.max_episodes:
            raise ConfigError("study: need 1 <= min_episodes <= max_episodes")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (recorded in the results)."""
        d = asdict(self)
        d["parts"] = {k: list(v) for k, v in self.parts.items()}
        return d

    def with_seeds(self, count: int) -> StudyGrid:
        """The same grid with seeds 1..count."""
        if count < 1:
            raise ConfigError(f"--seeds: expected a positive integer, got {count}")
        d = asdict(self)
        d["seeds"] = tuple(range(1, count + 1))
        return StudyGrid(**d)


def quick_grid() -> StudyGrid:
    """About 1.5 minutes on two idle cores: three families, n up to 12, c = 1..5, 5 seeds."""
    return StudyGrid(
        name="quick",
        parts={
            "module": (4, 6, 8, 10, 12),
            "chain": (4, 6, 8, 10, 12),
            "loose": (4, 5, 6, 7, 8),
        },
        tls=(1, 2, 3, 4, 5),
        # The paper's learners only: SBC's, checked at the same geometric checkpoints,
        # read their strategy by sweeping their learned model at every one, which made
        # this sweep take over an hour; they run in the full grid and in custom grids.
        learners=PAPER_LEARNERS,
        seeds=(1, 2, 3, 4, 5),
        max_episodes=1_000_000,
        # Every trial judges its criterion by exact policy evaluation over all states
        # (about a CPU second per evaluation at a million states, one to three per
        # trial), so the largest cells dominate the sweep: module n = 8 at c = 5 (944,784
        # states) alone took a tenth of it. The quick sweep keeps to cells of at most
        # 700,000 states (c = 5 up to n = 8 for the chain, n = 6 for the others).
        max_solver_states=700_000,
    )


def full_grid() -> StudyGrid:
    """All three families over 4 <= n <= 16, c = 1..5, 10 seeds.

    Far longer than the quick grid: its cells reach 20 M states, and every trial
    evaluates its strategies exactly over all of them (seconds per evaluation at
    millions of states), besides the exact solve of each cell. Meant for a cluster
    (``--backend ray``) or a long run.
    """
    return StudyGrid(
        name="full",
        parts={
            "module": (4, 6, 8, 10, 12, 14, 16),
            "chain": (4, 6, 8, 10, 12, 14, 16),
            "loose": (4, 5, 6, 7, 8, 9, 10),
        },
        tls=(1, 2, 3, 4, 5),
        seeds=tuple(range(1, 11)),
        max_episodes=3_000_000,
    )


GRIDS = {"quick": quick_grid, "full": full_grid}


def checkpoints(first: int, ratio: float, budget: int) -> list[int]:
    """Geometric episode checkpoints ``first, first*ratio, ...``, ending exactly at ``budget``."""
    out: list[int] = []
    e = float(first)
    while int(e) < budget:
        if not out or int(e) > out[-1]:
            out.append(int(e))
        e *= ratio
    out.append(budget)
    return out


@lru_cache(maxsize=256)
def deferral_states(family: str, n: int, c: int) -> tuple[int, ...]:
    """States each of the c agents of ``sbc-multi`` can see (``[a, tl_i, U_i, W_i, N_i]``)."""
    return tuple(deferral_agent_states(make_family(family, n), c))


def learner_states(learner: str, feasible: int, n: int, c: int, family: str = "module") -> int:
    """Rows of all the learner's Q-matrices together if it explores everything.

    One agent: ``F (n+1)^c``; c agents: c tables of ``F (n+1)``; shared Q: one table;
    ``sbc-multi``: the sum of its agents' :func:`deferral_states` (``family`` needed).
    """
    if learner in FULL_STATE:
        return feasible * (n + 1) ** c
    if learner == "multi":
        return c * feasible * (n + 1)
    if learner == "sbc-multi":
        return sum(deferral_states(family, n, c))
    return feasible * (n + 1)


def table_states(learner: str, feasible: int, n: int, c: int, family: str = "module") -> int:
    """Rows of one of the learner's Q-matrices if it explores everything.

    One agent: its only table, ``F (n+1)^c``; c agents (separate or shared): one table of
    ``F (n+1)`` rows whatever c is; ``sbc-multi``: its largest table (agent c's).
    """
    if learner in FULL_STATE:
        return feasible * (n + 1) ** c
    if learner == "sbc-multi":
        return max(deferral_states(family, n, c))
    return feasible * (n + 1)


def budget(
    grid: StudyGrid, learner: str, feasible: int, n: int, c: int, family: str = "module"
) -> int:
    """Episode budget: grows with the learner's state space, within the grid's bounds."""
    want = grid.episodes_per_state * learner_states(learner, feasible, n, c, family)
    return int(min(grid.max_episodes, max(grid.min_episodes, want)))


def learner_config(grid: StudyGrid, learner: str, seed: int, episodes: int) -> dict[str, Any]:
    """Keyword arguments of :class:`learning.config.LearnerConfig` for one trial.

    SBC's learners keep their own defaults except the budget (episodes, like the paper's,
    so that every learner is checked at the same checkpoints) and a constant exploration
    rate (the multi-agent learner's; the single agent explores by optimism, not epsilon).
    """
    if learner.startswith("sbc-"):
        return {
            "preset": "sbc",
            "agents": learner.removeprefix("sbc-"),
            "episodes": episodes,
            "epsilon_start": grid.epsilon,
            "epsilon_end": grid.epsilon,
            "exploration_fraction": 0.0,
            "max_cycles": grid.max_cycles,
            "seed": seed,
            "eval_seed": seed,
            "curve_points": 1,
        }
    return {
        "preset": "paper",
        "agents": "single" if learner == "single" else "multi",
        "shared_q": learner == "multi-shared",
        "episodes": episodes,
        "alpha": grid.alpha,
        "alpha_end": grid.alpha,
        "alpha_decay_start": 1.0,  # constant rate, like epsilon
        "gamma": grid.gamma,
        "epsilon_start": grid.epsilon,
        "epsilon_end": grid.epsilon,
        "exploration_fraction": 0.0,  # constant epsilon (see StudyGrid.epsilon)
        "max_cycles": grid.max_cycles,
        "seed": seed,
        # The sampled pre-screens draw from the trial seed too (a separate stream by
        # purpose, see learning.seeding); the criterion itself is exact.
        "eval_seed": seed,
        "curve_points": 1,  # the study checks the criterion at its own checkpoints
    }


@dataclass
class Plan:
    """The tasks of a grid.

    Attributes:
        solves: One solve task per cell that runs at least one learner.
        trials: Cell key -> the trial tasks waiting for that cell's optimum.
        skipped: Records of (cell, learner) pairs not run, with the reason.
        cells: State counts of every (family, n, c) of the grid, run or not.
    """

    solves: list[dict[str, Any]]
    trials: dict[tuple[str, int, int], list[dict[str, Any]]]
    skipped: list[dict[str, Any]]
    cells: list[dict[str, Any]]

    @property
    def n_tasks(self) -> int:
        return len(self.solves) + sum(len(v) for v in self.trials.values())


def cell_info(family: str, n: int, c: int) -> dict[str, Any]:
    """State counts of one cell (cheap: no solving)."""
    product = make_family(family, n)
    feasible = len(feasible_masks(product))
    return {
        "family": family,
        "n": n,
        "tls": c,
        "feasible": feasible,
        "env_states": count_states(product, c),
        "env_states_without_rules": count_states(product, c, rules=False),
        "agent_states": count_agent_states(product),
    }


def plan(grid: StudyGrid) -> Plan:
    """Expand a grid into solve tasks, trial tasks and skipped records (see module doc)."""
    solves: list[dict[str, Any]] = []
    trials: dict[tuple[str, int, int], list[dict[str, Any]]] = {}
    skipped: list[dict[str, Any]] = []
    cells: list[dict[str, Any]] = []
    for family, ns in grid.parts.items():
        for n in ns:
            for c in grid.tls:
                info = cell_info(family, n, c)
                cells.append(info)
                states = info["env_states"]
                cell_trials: list[dict[str, Any]] = []
                for learner in grid.learners:
                    reason = None
                    if states > grid.max_solver_states:
                        reason = (
                            f"exact optimum infeasible: F*(n+1)^c = {states:,} states "
                            f"> cap {grid.max_solver_states:,}"
                        )
                    elif learner in FULL_STATE and c > grid.max_single_tls:
                        reason = f"single agent: c = {c} > cap {grid.max_single_tls}"
                    elif learner in FULL_STATE and states > grid.max_single_states:
                        reason = f"single agent: {states:,} states > cap {grid.max_single_states:,}"
                    if reason is not None:
                        skipped.append({**info, "learner": learner, "reason": reason})
                        continue
                    eps = budget(grid, learner, info["feasible"], n, c, family)
                    for seed in grid.seeds:
                        cell_trials.append(
                            {
                                "kind": "trial",
                                **info,
                                "learner": learner,
                                "seed": seed,
                                "budget_episodes": eps,
                                "checkpoints": checkpoints(
                                    grid.first_checkpoint, grid.checkpoint_ratio, eps
                                ),
                                "tolerance": grid.tolerance,
                                "config": learner_config(grid, learner, seed, eps),
                            }
                        )
                if cell_trials:
                    solves.append({"kind": "solve", **info})
                    trials[(family, n, c)] = cell_trials
    # Cheap solves first, so that trials can start while the big ones are solved.
    solves.sort(key=lambda t: t["env_states"])
    return Plan(solves, trials, skipped, cells)
