"""``sbc demo``: the whole pipeline on the paper's module, outputs under ``./sbc-demo/``.

Learn the 3-TL module with three agents and the management component, write the control
model and its learning curve, evaluate it against the exact optimum, then run it on the
PyBullet cell and record a GIF of the robot assembling the module.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

from sbc.cli._common import CommandResult, Stages, non_negative
from sbc.kernel.atomic import make_folder
from sbc.kernel.errors import ConfigError

HELP = "learn the 3-TL module with multiple agents, run it in PyBullet, record a GIF"

#: The demo's film: the belt and the station close up ("work" camera), large enough that
#: every part of the layout 'sbc layout init' writes (25 mm and more) spans 20 px.
DEMO_SIZE = "720x540"
DEMO_CAMERA = "work"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", default="sbc-demo", help="output folder (default ./sbc-demo)")
    p.add_argument("--seed", type=int, default=1, help="seed of learning and of the run")
    p.add_argument(
        "--tls", type=int, help="transfer locations (default 3: the module file's [cell] tls)"
    )
    p.add_argument("--interface", default="pybullet", help="backend for the run (default pybullet)")
    p.add_argument("--no-record", action="store_true", help="skip the GIF")
    p.add_argument(
        "--size", default=DEMO_SIZE, metavar="WxH", help=f"GIF frame size (default {DEMO_SIZE})"
    )


def _args(command: Any, *argv: str) -> argparse.Namespace:
    """Arguments for another subcommand, parsed by its own parser (so its defaults hold)."""
    parser = argparse.ArgumentParser(prog=f"sbc {command.__name__.rsplit('.', 1)[-1]}")
    command.add_arguments(parser)
    return parser.parse_args(list(argv))


def execute(args: argparse.Namespace) -> dict[str, Any]:
    from sbc.cli import evaluate, layout, learn, run

    seed = non_negative("--seed", args.seed)
    from sbc.api import product_and_tls

    tls = product_and_tls(None, args.tls, "--tls")[1]  # every option before the folder

    from interfaces.recording import parse_size

    parse_size(args.size)
    from interfaces import available_interfaces

    if args.interface not in available_interfaces():
        raise ConfigError(
            f"--interface: unknown interface {args.interface!r}; expected one of "
            f"{', '.join(available_interfaces())}"
        )
    out = make_folder("--out", args.out)
    t0 = time.perf_counter()
    stages = Stages("demo", 4)
    stages(f"learning the module on {tls} TLs with {tls} agents")
    cm_path = out / "control_model.json"
    curve = out / "learning_curve.png"
    learned = learn.execute(
        _args(
            learn,
            "--tls",
            str(tls),
            "--agents",
            "multi",
            "--seed",
            str(seed),
            "--out",
            str(cm_path),
            "--curve",
            str(curve),
        )  # fmt: skip
    )
    stages("evaluating the control model exactly against the optimum")
    ev = evaluate.execute(_args(evaluate, str(cm_path)))
    # The cell from the product, no hand-placed coordinates (its parts are larger than the
    # built-in layout's 12 mm pins, so the film shows them).
    layout_path = out / "layout.toml"
    stages("writing the cell's layout (sbc layout init)")
    layout.execute(_args(layout, "init", "--tls", str(tls), "--out", str(layout_path)))
    gif = None if args.no_record else out / "assembly.gif"
    stages(f"running it on {args.interface}" + (f", recording {gif}" if gif else ""))
    record = ["--record", str(gif), "--camera", DEMO_CAMERA, "--size", args.size] if gif else []
    ran = run.execute(
        _args(
            run,
            str(cm_path),
            "--interface",
            args.interface,
            "--seed",
            str(seed),
            "--log",
            str(out / "task_log.jsonl"),
            "--layout",
            str(layout_path),
            *record,
        )  # fmt: skip
    )
    result: dict[str, Any] = {
        "tls": tls,
        "agents": "multi",
        "episodes": learned["episodes"],
        "learn_seconds": learned["wall_seconds"],
        "success_probability": ev["success_probability"],
        "mean_cycles": ev["mean_cycles"],
        "optimal_mean_cycles": ev["optimal_mean_cycles"],
        "gap_percent": ev["gap_percent"],
        "assembled": ran["assembled"],
        "cycles": ran["cycles"],
        "sim_seconds": ran["sim_seconds"],
        "realtime_factor": ran["realtime_factor"],
        "control_model": str(cm_path),
        "layout": str(layout_path),
        "learning_curve": str(curve),
        "task_log": str(out / "task_log.jsonl"),
    }
    for key in ("record", "record_final"):
        if key in ran:
            result[key] = ran[key]
    result["wall_seconds"] = time.perf_counter() - t0
    return CommandResult(result, exit_code=getattr(ran, "exit_code", 0))
