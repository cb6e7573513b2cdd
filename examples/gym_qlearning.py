"""Tabular Q-learning through the Gymnasium API, evaluated exactly.

A slow but standard loop: ``gymnasium.make("sbc/AssemblyCell-v0", ...)``, a dict
Q-table, epsilon-greedy exploration and the update of formula (3) of the paper,

    Q(s, a) <- Q(s, a) + alpha * (r + gamma * max_a' Q(s', a') - Q(s, a)),

with no bootstrap after a terminal step. The learned greedy strategy is then written
as an ordinary full-state strategy table (:func:`control_models.strategy.table_from_policy`),
evaluated exactly on the known MDP (:func:`learning.evaluation.evaluate_strategy_exact`)
and compared with the exact optimum (:func:`learning.solver.solve`).

Action masks: exploration and the greedy choice use ``info["action_mask"]``, so the
learner never tries a forbidden action. That is formula (3) with the paper's -inf
taken literally: a -inf action is never greedy and never the max in a target, so the
only thing the mask saves is the one try per state that would teach the -inf.

Run: ``python examples/gym_qlearning.py [--episodes N] [--seed S]`` (a few seconds).
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import gymnasium
import numpy as np

# Allow `python examples/gym_qlearning.py` from a checkout without installing.
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import learning  # noqa: E402,F401  (registers sbc/AssemblyCell-v0)
from control_models.strategy import table_from_policy  # noqa: E402
from learning.evaluation import evaluate_strategy_exact  # noqa: E402
from learning.model import CellModel  # noqa: E402
from learning.solver import solve  # noqa: E402
from sbc.kernel.product import Product, parse_product  # noqa: E402

State = tuple[int, ...]


def small_product() -> Product:
    """Four parts: 1 first, 2 and 3 in any order, 4 last (5 assembly states)."""
    data = {
        "product": {"name": "small-4", "rules": ["2 after 1", "3 after 1", "4 after all"]},
        "parts": [
            {"number": 1, "name": "base"},
            {"number": 2, "name": "left pin"},
            {"number": 3, "name": "right pin"},
            {"number": 4, "name": "cover"},
        ],
    }
    return parse_product(data, "small-4")[0]


def greedy(q: dict[State, np.ndarray], state: State, mask: np.ndarray) -> int:
    """Best permitted action; ties (and unseen states) go to the lowest action, None first
    (always permitted), as the kernel's deterministic greedy does."""
    values = q.get(state)
    if values is None:
        return 0
    return int(np.argmax(np.where(mask.astype(bool), values, -np.inf)))


@dataclass(frozen=True)
class Result:
    """What the example learned and how the kernel rated it.

    Attributes:
        episodes: Training episodes run through Gymnasium.
        steps: Environment steps of training.
        train_seconds: Wall time of training.
        states: Entries of the full-state strategy table.
        strategy: The strategy table ``{state: action}``.
        success: Fraction of evaluation episodes that completed the assembly.
        mean_cycles: Mean cycles of the successful evaluation episodes.
        optimal_mean_cycles: The exact optimum (value iteration).
        gap: ``mean_cycles / optimal_mean_cycles - 1``.
    """

    episodes: int
    steps: int
    train_seconds: float
    states: int
    strategy: dict[State, int]
    success: float
    mean_cycles: float
    optimal_mean_cycles: float
    gap: float


def train(
    product: Product,
    tls: int,
    episodes: int,
    seed: int,
    alpha: tuple[float, float] = (0.5, 0.05),
    gamma: float = 0.95,
    epsilon: tuple[float, float] = (1.0, 0.02),
    decay_fraction: float = 0.5,
) -> tuple[dict[State, np.ndarray], int]:
    """Q-learning over the Gymnasium API; returns the Q-table and the steps taken.

    Alpha and epsilon fall linearly from their first to their second value over
    ``decay_fraction`` of the episodes, then stay.
    """
    env = gymnasium.make("sbc/AssemblyCell-v0", tls=tls, product=product)
    rng = np.random.default_rng(seed)  # exploration; the env has its own seeded stream
    q: dict[State, np.ndarray] = {}
    n_actions = int(env.action_space.n)
    decay = max(1.0, decay_fraction * episodes)
    steps = 0
    obs, info = env.reset(seed=seed)
    for ep in range(episodes):
        if ep:
            obs, info = env.reset()  # continues the seeded stream
        frac = min(1.0, ep / decay)
        eps = epsilon[0] + (epsilon[1] - epsilon[0]) * frac
        lr = alpha[0] + (alpha[1] - alpha[0]) * frac
        state: State = tuple(obs.tolist())
        mask = info["action_mask"]
        while True:
            if rng.random() < eps:
                action = int(rng.choice(np.flatnonzero(mask)))
            else:
                action = greedy(q, state, mask)
            obs, reward, terminated, truncated, info = env.step(action)
            steps += 1
            row = q.setdefault(state, np.zeros(n_actions))
            nxt: State = tuple(obs.tolist())
            target = float(reward)
            if not terminated:
                # bootstrap over the permitted actions of s' (the -inf ones never win)
                nrow = q.get(nxt)
                if nrow is not None:
                    target += gamma * float(np.max(nrow[info["action_mask"].astype(bool)]))
            row[action] += lr * (target - row[action])
            if terminated or truncated:
                break
            state, mask = nxt, info["action_mask"]
    env.close()
    return q, steps


def main(
    episodes: int = 10_000,
    seed: int = 0,
    tls: int = 2,
    product: Product | None = None,
    verbose: bool = True,
) -> Result:
    """Train through Gymnasium, convert, evaluate exactly, compare to the optimum.

    Raises:
        ControlModelError: if the greedy strategy picked a forbidden action (it cannot
            with masked greedy choice; the check keeps the strategy table honest).
    """
    product = product or small_product()
    t0 = time.perf_counter()
    q, steps = train(product, tls, episodes, seed)
    seconds = time.perf_counter() - t0

    model = CellModel(product, tls)

    def policy(s: State) -> int:
        return greedy(q, s, model.permitted_actions(s).astype(np.int8))

    strategy = table_from_policy(product, tls, policy, "the Gymnasium-learned strategy")
    ev = evaluate_strategy_exact(product, tls, strategy)
    optimum = solve(product, tls).optimal_mean_cycles
    result = Result(
        episodes=episodes,
        steps=steps,
        train_seconds=seconds,
        states=len(strategy),
        strategy=strategy,
        success=ev.success_probability,
        mean_cycles=ev.mean_cycles,
        optimal_mean_cycles=optimum,
        gap=ev.mean_cycles / optimum - 1.0,
    )
    if verbose:
        for key in (
            "episodes", "steps", "train_seconds", "states", "success", "mean_cycles",
            "optimal_mean_cycles",
        ):  # fmt: skip
            value = getattr(result, key)
            print(f"{key}: {value:.4f}" if isinstance(value, float) else f"{key}: {value}")
        print(f"gap_percent: {100 * result.gap:.4f}")  # as the sbc commands print it
    return result


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=10_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--tls", type=int, default=2)
    args = parser.parse_args()
    main(episodes=args.episodes, seed=args.seed, tls=args.tls)
