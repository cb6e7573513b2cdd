"""``sbc learn``: Q-learning with one agent or c agents, written as a control model."""

from __future__ import annotations

import argparse
import time
from typing import Any

from control_models import save_control_model
from learning.config import LearnerConfig
from learning.counting import count_agent_states, count_states
from learning.pipeline import control_model_from_learner
from learning.plots import plot_learning_curve
from learning.solver import solve
from learning.trainer import Learner
from sbc.atomic import check_writable
from sbc.commands._common import (
    add_product_args,
    gap,
    non_negative,
    positive,
    product_and_tls,
    progress_bar,
)
from sbc.errors import ConfigError

HELP = "learn an assembly strategy by Q-learning and write it as a control model"


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_product_args(p)
    p.add_argument("--agents", choices=["single", "multi"], default="single")
    p.add_argument("--shared-q", action="store_true", help="multi: agents share one Q-matrix")
    p.add_argument(
        "--episodes", type=int, help="training episodes (default depends on learner and c)"
    )
    p.add_argument("--seed", type=int, default=1, help="the one seed of the run (default 1)")
    p.add_argument("--out", default="cm.json", help="control-model file to write (default cm.json)")
    p.add_argument("--curve", help="learning-curve PNG (default: next to --out, .png)")
    p.add_argument("--alpha", type=float, help="learning rate")
    p.add_argument("--gamma", type=float, help="discount factor")
    p.add_argument("--epsilon-end", type=float, help="final exploration rate")
    p.add_argument(
        "--exploration-fraction", type=float, help="fraction of episodes of epsilon decay"
    )
    p.add_argument("--max-cycles", type=int, help="cycle cap per episode")


def config_from_args(args: argparse.Namespace) -> LearnerConfig:
    """The learner config the arguments describe."""
    if args.episodes is not None:
        positive("--episodes", args.episodes)
    non_negative("--seed", args.seed)
    kw: dict[str, Any] = {"agents": args.agents, "shared_q": args.shared_q}
    if args.shared_q and args.agents != "multi":
        raise ConfigError("--shared-q: only valid with --agents multi")
    for name in ("episodes", "alpha", "gamma", "epsilon_end", "exploration_fraction", "max_cycles"):
        value = getattr(args, name)
        if value is not None:
            kw[name] = value
    kw["seed"] = args.seed
    return LearnerConfig(**kw)


def execute(args: argparse.Namespace) -> dict[str, Any]:
    product, tls = product_and_tls(args)
    config = config_from_args(args)
    out = check_writable(args.out)
    curve_path = check_writable(args.curve) if args.curve else out.with_suffix(".png")
    learner = Learner.create(product, tls, config)
    optimum = solve(product, tls).optimal_mean_cycles
    t0 = time.perf_counter()
    with progress_bar(learner.total_episodes, f"learn {config.agents} c={tls}") as bar:
        learner.train(progress=bar.update)
    final = learner.evaluate()
    cm = control_model_from_learner(
        learner,
        metadata={
            "evaluation": {
                "episodes": final.episodes,
                "success": final.success,
                "mean_cycles": final.mean_cycles,
            },
            "optimal_mean_cycles": optimum,
        },
    )
    save_control_model(cm, out)
    wall = time.perf_counter() - t0
    plot_learning_curve(
        learner.curve, optimum, curve_path, f"{product.name}, c = {tls}, {config.agents} agent(s)"
    )
    steps = int(learner.stats[1])
    result: dict[str, Any] = {
        "agents": config.agents,
        "tls": tls,
        "episodes": learner.episode,
        "steps": steps,
        "states": count_states(product, tls),
        "explored_states": sum(learner.explored_states),
        "wall_seconds": wall,
        "train_seconds": learner.train_seconds,
        "steps_per_second": steps / learner.train_seconds if learner.train_seconds else 0.0,
        "success": final.success,
        "mean_cycles": final.mean_cycles,
        "optimal_mean_cycles": optimum,
        "gap": gap(final.mean_cycles, optimum),
        "strategy_states": len(cm.strategy),
    }
    if config.agents == "multi":
        result["shared_q"] = config.shared_q
        result["agent_states"] = count_agent_states(product)
        result["agent_explored_states"] = ",".join(str(x) for x in learner.explored_states)
    result["out"] = str(out)
    result["curve"] = str(curve_path)
    return result
