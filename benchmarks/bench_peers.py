"""What a user would try instead: stable-baselines3 DQN, sb3-contrib MaskablePPO and plain
tabular Q-learning on the Gymnasium environment, against SBC's learners, judged exactly.

Every learner trains on the same cell through its own loop; the strategy it ends with
(the greedy action of every state, computed for all dense states at once) is evaluated
exactly on the known MDP. Budgets are in environment steps (results never depend on
the clock); the wall seconds each took on this machine are printed beside them. The
peers get more steps and wall time than SBC's learners, not less. ``F`` marks a strategy
that can fail (it never completes from some start state, or picks a forbidden action).

    pip install -e ".[bench]"                       # stable-baselines3, sb3-contrib, torch
    python benchmarks/bench_peers.py                # module on 3 TLs, seed 1
    python benchmarks/bench_peers.py --cell three-1after2-c4 --peer-steps 300000
    python benchmarks/bench_peers.py --peers tabular --tabular-steps 2000000 --no-sbc

The peers' settings are their libraries' defaults (MlpPolicy), the discount 0.99, the
environment's own reward (1 on completion, -1 for a forbidden action) and, for
MaskablePPO, the environment's action mask. The tabular learner is the one of
``examples/gym_qlearning.py`` (formula (3) with the action mask).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))

from suite import CELLS, exact_mean, product_of  # noqa: E402


def dense_observations(space) -> np.ndarray:  # noqa: ANN001
    """Every dense state as the environment's observation ``[a_1..a_n, tl_1..tl_c]``."""
    idx = np.arange(space.size)
    n = space.n_parts
    masks = space.masks[idx // space.belts]
    assembly = np.stack([np.where((masks >> p) & 1, p + 1, 0) for p in range(n)], axis=1)
    return np.concatenate([assembly, space.digits(idx)], axis=1).astype(np.int64)


def permitted(product, space) -> np.ndarray:  # noqa: ANN001
    """``(states, c + 1)`` the action mask of every dense state (None always permitted)."""
    idx = np.arange(space.size)
    masks = space.masks[idx // space.belts]
    tl = space.digits(idx)
    pre = np.array(product.prerequisite_masks, dtype=np.int64)
    out = np.ones((space.size, space.tls + 1), dtype=bool)
    for k in range(space.tls):
        part = tl[:, k]
        p0 = np.maximum(part - 1, 0)
        out[:, k + 1] = (part > 0) & ((masks >> p0) & 1 == 0) & ((masks & pre[p0]) == pre[p0])
    return out


def run_sb3(kind: str, product, tls: int, steps: int, seed: int):  # noqa: ANN001, ANN201
    import gymnasium

    import learning.gym_env  # noqa: F401  (registers sbc/AssemblyCell-v0)

    env = gymnasium.make("sbc/AssemblyCell-v0", tls=tls, product=product)
    if kind == "dqn":
        from stable_baselines3 import DQN

        model = DQN("MlpPolicy", env, gamma=0.99, seed=seed, verbose=0)
    else:
        from sb3_contrib import MaskablePPO
        from sb3_contrib.common.wrappers import ActionMasker

        env = ActionMasker(env, lambda e: e.unwrapped.action_masks())
        model = MaskablePPO("MlpPolicy", env, gamma=0.99, seed=seed, verbose=0)
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps)
    return model, time.perf_counter() - t0


def sb3_actions(kind: str, model, product, space) -> np.ndarray:  # noqa: ANN001
    obs = dense_observations(space)
    if kind == "dqn":
        actions, _ = model.predict(obs, deterministic=True)
    else:
        actions, _ = model.predict(obs, deterministic=True, action_masks=permitted(product, space))
    return np.asarray(actions, dtype=np.int64)


def tabular(product, tls: int, steps: int, seed: int) -> tuple[np.ndarray, float, int]:  # noqa: ANN001
    """The Gymnasium tabular learner, run until ``steps`` environment steps."""
    import gym_qlearning as G

    import learning.gym_env  # noqa: F401  (registers sbc/AssemblyCell-v0)
    from sbc.kernel.mdp import state_space

    episodes = 1000
    while True:  # the example counts episodes: grow them until the step budget is used
        t0 = time.perf_counter()  # the last run's seconds: the shorter tries do not count
        q, used = G.train(product, tls, episodes, seed)
        seconds = time.perf_counter() - t0
        if used >= steps or episodes > 10**7:
            break
        episodes = int(episodes * max(1.5, steps / max(used, 1)))
    space = state_space(product, tls)
    obs = dense_observations(space)
    allowed = permitted(product, space)
    actions = np.array([
        G.greedy(q, tuple(o.tolist()), m.astype(np.int8)) for o, m in zip(obs, allowed, strict=True)
    ])  # fmt: skip
    return actions, seconds, used


def sbc_learner(agents: str, product, tls: int, seed: int):  # noqa: ANN001, ANN201
    from learning.config import LearnerConfig
    from learning.trainer import Learner

    learner = Learner.create(product, tls, LearnerConfig(agents=agents, seed=seed, curve_points=1))
    learner.train()
    return learner.dense_actions(), learner.train_seconds, int(learner.stats[1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cell", default="module-3", help="a cell of benchmarks/suite.py")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--peer-steps", type=int, default=200_000, help="steps of each peer")
    ap.add_argument(
        "--tabular-steps", type=int, help="steps of the tabular learner (default: --peer-steps)"
    )
    ap.add_argument("--peers", default="dqn,maskable-ppo,tabular")
    ap.add_argument("--no-sbc", action="store_true", help="the peers' rows only")
    args = ap.parse_args()
    cell = next(c for c in CELLS if c.name == args.cell)
    from learning.solver import solve
    from sbc.kernel.mdp import state_space

    product, tls = product_of(cell), cell.tls
    space = state_space(product, tls)
    optimum = solve(product, tls).optimal_mean_cycles
    print(f"# {cell.name}: {space.size:,} states, optimum {optimum:.4f} cycles, seed {args.seed}")
    print("| learner | steps | wall s | exact gap of its greedy strategy |")
    print("|---|---|---|---|")

    def row(name: str, actions: np.ndarray, seconds: float, steps: int) -> None:
        mean = exact_mean(product, tls, actions, None)
        gap = "F (can fail)" if mean is None else f"{100 * (mean / optimum - 1):.3f} %"
        print(f"| {name} | {steps:,} | {seconds:.1f} | {gap} |", flush=True)

    for agents in () if args.no_sbc else ("single", "multi"):
        a, s, n = sbc_learner(agents, product, tls, args.seed)
        row(f"SBC {'one agent (Dyna-Q)' if agents == 'single' else 'c agents (deferral)'}", a, s, n)
    for peer in args.peers.split(","):
        if peer == "tabular":
            a, s, n = tabular(product, tls, args.tabular_steps or args.peer_steps, args.seed)
            row("tabular Q-learning via Gymnasium (Python)", a, s, n)
            continue
        kind = "dqn" if peer == "dqn" else "ppo"
        try:
            model, s = run_sb3(kind, product, tls, args.peer_steps, args.seed)
        except ImportError:
            print(f"| {peer} | - | - | not installed: pip install -e '.[bench]' |")
            continue
        label = "stable-baselines3 DQN" if kind == "dqn" else "sb3-contrib MaskablePPO"
        row(label, sb3_actions(kind, model, product, space), s, args.peer_steps)


if __name__ == "__main__":
    main()
