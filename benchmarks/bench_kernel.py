"""Speed of the cell's hot paths (issue 26's targets), with the machine's load.

Prints, for the paper's module unless stated otherwise:

- ``env_steps_per_s``: ``AssemblyCellEnv(tls=3).step`` from a Python loop (target >= 100k),
  with action 0 (None) and with uniform random actions (most are forbidden: episodes of a
  step or two, so this loop is dominated by ``reset``); also through ``gymnasium.make``
  (its checker and order-enforcing wrappers);
- ``vector_steps_per_s``: ``AssemblyCellVectorEnv(num_envs=1024, tls=3)`` stepping every
  sub-environment in compiled code (target >= 5 M), random and None actions;
- ``solver_states_per_s``: ``learning.solver.solve`` on the module at n = 16, c = 4
  (2,672,672 states; target >= 1 M), compiled code loaded beforehand, and ``sbc solve``
  end to end in a fresh process (imports and numba's cache loading included);
- ``kernel_steps_per_s`` against a plain standalone numba tabular Q-learner on the same
  cell (3 TLs, one agent, the paper preset's schedule; dense Q array indexed by state,
  argmax greedy, numba's own generator): the issue asks the kernel for >= 1.2x.

Every measurement is repeated (:data:`ROUNDS`; kernel and plain learner interleaved, one
seed each) and given as the median and the best per wall second, and the median per CPU
second of this process: on a shared machine the wall figure falls with the load, the CPU
figure less (it still counts cache contention and a virtual machine's stolen time). The
load average is printed before and after.

    python benchmarks/bench_kernel.py [--quick]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from numba import njit

ROOT = Path(__file__).resolve().parents[1]


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


#: Repetitions of every measurement (the median and the best are printed).
ROUNDS = 3


def timed(fn: Callable[[], int], rounds: int | None = None) -> tuple[list[float], list[float]]:
    """Rates per wall second and per CPU second of the count ``fn`` returns, one per round."""
    wall, cpu = [], []
    for _ in range(rounds or ROUNDS):
        t, c = time.perf_counter(), time.process_time()
        count = fn()
        wall.append(count / (time.perf_counter() - t))
        cpu.append(count / max(time.process_time() - c, 1e-9))
    return wall, cpu


def show(key: str, rates: tuple[list[float], list[float]]) -> None:
    wall, cpu = rates
    print(
        f"{key}: median {statistics.median(wall):,.0f} per wall s (best {max(wall):,.0f}), "
        f"median {statistics.median(cpu):,.0f} per CPU s"
    )


# -- 1. the scalar environment ------------------------------------------------------------------
def bench_env(steps: int) -> None:
    import gymnasium as gym

    import learning  # noqa: F401  (registers the id)
    from learning.gym_env import AssemblyCellEnv

    rng = np.random.default_rng(0)
    loops = {"none": [0] * steps, "random": rng.integers(0, 4, size=steps).tolist()}
    for label, make in (
        ("AssemblyCellEnv", lambda: AssemblyCellEnv(tls=3)),
        ("gymnasium.make", lambda: gym.make("sbc/AssemblyCell-v0", tls=3)),
    ):
        for name, actions in loops.items():
            env = make()
            env.reset(seed=0)

            def run(env=env, actions=actions) -> int:
                step, reset = env.step, env.reset
                for a in actions:
                    _, _, term, trunc, _ = step(a)
                    if term or trunc:
                        reset()
                return len(actions)

            show(f"env_steps_per_s ({label}, {name} actions)", timed(run))


# -- 2. the vector environment ------------------------------------------------------------------
def bench_vector(calls: int, num_envs: int = 1024) -> None:
    from learning.vector_env import AssemblyCellVectorEnv

    envs = AssemblyCellVectorEnv(num_envs=num_envs, tls=3)
    envs.reset(seed=0)
    envs.step(np.zeros(num_envs, dtype=np.int64))  # compile or load the kernel
    rng = np.random.default_rng(0)
    pool = {
        "random": [rng.integers(0, 4, size=num_envs) for _ in range(16)],
        "none": [np.zeros(num_envs, dtype=np.int64)],
    }
    for name, actions in pool.items():

        def run(actions=actions) -> int:
            for i in range(calls):
                envs.step(actions[i % len(actions)])
            return calls * num_envs

        show(f"vector_steps_per_s ({num_envs} envs, {name} actions)", timed(run))


# -- 3. the exact solver ------------------------------------------------------------------------
def bench_solver() -> None:
    from learning.families import _module_rules, make_family
    from learning.solver import solve
    from sbc.kernel.mdp import state_count

    solve(make_family("module", 8), 5)  # compiled path: load the cache outside the timing
    product = make_family("module", 16)
    states = state_count(product, 4)
    holder: list[float] = []

    def run() -> int:
        holder.append(solve(product, 4).optimal_mean_cycles)
        return states

    show(f"solver_states_per_s (module n=16 c=4, {states:,} states)", timed(run))
    print(f"solver_optimal_mean_cycles (n=16 c=4): {holder[0]:.6f}")
    rules, names = _module_rules(16)
    text = ['[product]\nname = "module-16"\nrules = [' + ", ".join(f'"{r}"' for r in rules) + "]"]
    text += [f'[[parts]]\nnumber = {i}\nname = "{nm}"' for i, nm in enumerate(names, 1)]
    with tempfile.TemporaryDirectory() as tmp:
        toml = Path(tmp) / "module16.toml"
        toml.write_text("\n".join(text) + "\n", encoding="utf-8")
        cmd = [sys.executable, "-c", "from sbc.cli import main; main()", "solve"]
        cmd += ["--product", str(toml), "--tls", "4"]
        t = time.perf_counter()
        out = subprocess.run(cmd, capture_output=True, text=True, check=True, cwd=ROOT)
        wall = time.perf_counter() - t
    line = next(x for x in out.stdout.splitlines() if x.startswith("optimal_mean_cycles"))
    print(f"sbc_solve_end_to_end (n=16 c=4): {wall:.2f} s, {states / wall:,.0f} states/s; {line}")


# -- 4. the learning kernel against a plain Q-learner -------------------------------------------
@njit(cache=False)
def plain_q_learning(
    up, n, c, full, episodes, sched, max_cycles, forbidden_reward, seed, ties, loops=False
):  # noqa: ANN001, ANN201
    """Textbook tabular Q-learning on dense state indices ``mask index * (n+1)^c + belt``;
    greedy ties broken at random when ``ties``, else to the first maximum (``argmax``).

    ``loops``: the next state's best value by a loop over its row instead of
    ``q[s'].max()``, whose row view costs numba two reference-counting calls per step."""
    np.random.seed(seed)
    m = n + 1
    belts = m**c
    shift = belts // m
    q = np.zeros((up.shape[0] * belts, c + 1))
    eps0, eps1, eps_decay, alpha0, alpha1, a_start, a_len, gamma = sched
    steps = 0
    for ep in range(episodes):
        eps = max(eps1, eps0 - (eps0 - eps1) * ep / eps_decay) if eps_decay > 0 else eps1
        frac = (ep - a_start) / a_len if a_len > 0 else 0.0
        alpha = alpha0 if ep <= a_start else max(alpha1, alpha0 - (alpha0 - alpha1) * frac)
        mi = 0
        belt = np.random.randint(0, belts)
        for _ in range(max_cycles):
            s = mi * belts + belt
            if np.random.random() < eps:
                a = np.random.randint(0, c + 1)
            elif not ties:
                a = np.argmax(q[s])
            else:  # greedy, ties broken uniformly (as the kernel's single agent does)
                a, ties = 0, 1
                for k in range(1, c + 1):
                    if q[s, k] > q[s, a]:
                        a, ties = k, 1
                    elif q[s, k] == q[s, a]:
                        ties += 1
                        if np.random.randint(0, ties) == 0:
                            a = k
            new = np.random.randint(0, m)
            steps += 1
            b = belt
            if a > 0:
                w = m ** (a - 1)
                part = (b // w) % m
                j = up[mi, part]
                if j < 0:
                    q[s, a] += alpha * (forbidden_reward - q[s, a])
                    break
                b -= part * w
                mi = j
            belt = new + m * (b % shift)
            if mi == full:
                q[s, a] += alpha * (1.0 - q[s, a])
                break
            s2 = mi * belts + belt
            if loops:
                best = q[s2, 0]
                for k in range(1, c + 1):
                    best = max(best, q[s2, k])
            else:
                best = q[s2].max()
            q[s, a] += alpha * (gamma * best - q[s, a])
    return steps


def bench_kernel(episodes: int) -> None:
    from learning.config import LearnerConfig
    from learning.kernel import ST_EPISODES, ST_STEPS
    from learning.trainer import Learner
    from sbc.kernel.mdp import state_space
    from sbc.kernel.product import default_product

    product, tls = default_product(), 3
    cfg = LearnerConfig(preset="paper", episodes=episodes, curve_points=1, seed=1)
    # warm-up: compile or load the kernel and the tables' growth outside the timing
    Learner.create(product, tls, LearnerConfig(preset="paper", episodes=20_000)).train()
    space = state_space(product, tls)
    # up[i, p]: index of the mask after mounting part p on mask i, -1 where forbidden
    up = np.concatenate([np.full((len(space.masks), 1), -1), space.up], axis=1)
    full = len(space.masks) - 1
    sched = np.array(
        [
            cfg.epsilon_start, cfg.epsilon_final, cfg.decay_fraction * episodes, cfg.alpha,
            cfg.final_alpha, cfg.alpha_decay_start * episodes,
            (1.0 - cfg.alpha_decay_start) * episodes, cfg.gamma,
        ]
    )  # fmt: skip
    args = (up, product.n_parts, tls, full, episodes, sched, cfg.max_cycles, cfg.forbidden_reward)
    plain_q_learning(*args[:4], 10, *args[5:], 1, True)  # compile outside the timing
    plain_q_learning(*args[:4], 10, *args[5:], 1, True, True)
    kernel, plain, argmax, loops, kernel_len, plain_len = [], [], [], [], 0.0, 0.0
    for seed in range(1, 2 * ROUNDS):  # interleaved, so that both see the same load
        learner = Learner.create(product, tls, dataclasses.replace(cfg, seed=seed))
        learner.train()
        kernel.append(learner.stats[ST_STEPS] / learner.train_seconds)
        kernel_len = learner.stats[ST_STEPS] / learner.stats[ST_EPISODES]
        t0 = time.perf_counter()
        plain_steps = plain_q_learning(*args, seed, True)
        plain.append(plain_steps / (time.perf_counter() - t0))
        plain_len = plain_steps / episodes
        t0 = time.perf_counter()
        argmax.append(plain_q_learning(*args, seed, False) / (time.perf_counter() - t0))
        t0 = time.perf_counter()
        loops.append(plain_q_learning(*args, seed, True, True) / (time.perf_counter() - t0))
    k, p = statistics.median(kernel), statistics.median(plain)
    print(
        f"kernel_steps_per_s (paper preset, 3 TLs, {episodes:,} episodes, {len(kernel)} seeds): "
        f"median {k:,.0f} (best {max(kernel):,.0f}; {kernel_len:.1f} steps per episode)"
    )
    print(
        f"plain_q_steps_per_s (same cell, schedule and seeds): median {p:,.0f} "
        f"(best {max(plain):,.0f}; {plain_len:.1f} steps per episode)"
    )
    ratios = sorted(a / b for a, b in zip(kernel, plain, strict=True))
    print(
        f"kernel_over_plain: {k / p:.2f} (ratio of medians; per seed {ratios[0]:.2f}.."
        f"{ratios[-1]:.2f}; issue 26 asks >= 1.2)"
    )
    g = statistics.median(loops)
    print(
        f"kernel_over_plain_loops: {k / g:.2f} (the plain learner taking the next state's "
        f"best value by a loop, not a row view: median {g:,.0f} steps/s)"
    )
    g = statistics.median(argmax)
    print(
        f"kernel_over_plain_argmax: {k / g:.2f} (the plain learner with np.argmax, ties to "
        f"the lowest action, median {g:,.0f} steps/s: a different, wait-first exploration)"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps (noisier)")
    args = ap.parse_args()
    scale = 1 if args.quick else 4
    t0 = time.perf_counter()
    print(f"machine: {os.cpu_count()} CPUs, load average before: {load()}")
    bench_env(50_000 * scale)
    bench_vector(150 * scale)
    bench_solver()
    bench_kernel(50_000 * scale)
    print(f"load average after: {load()}")
    print(f"wall_seconds: {time.perf_counter() - t0:.1f}")


if __name__ == "__main__":
    main()
