"""``sbc demo``: the whole pipeline on the paper's module, outputs under ``./sbc-demo/``.

Learn the 3-TL module with three agents and the management component, write the control
model and its learning curve, evaluate it against the exact optimum, then run it on the
PyBullet cell and record a GIF of the robot assembling the module.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

from sbc.cli._common import (
    CommandResult,
    Stages,
    announce_compilation,
    non_negative,
    parts_progress,
)
from sbc.kernel.atomic import atomic_write_text, make_folder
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


def execute(args: argparse.Namespace) -> dict[str, Any]:
    """The demo as a sequence of API calls: learn, save, evaluate, layout, run."""
    import sbc
    from interfaces import available_interfaces
    from interfaces.recording import Recorder, parse_size
    from sbc.api import product_and_tls

    seed = non_negative("--seed", args.seed)
    tls = product_and_tls(None, args.tls, "--tls")[1]  # every option before the folder
    width, height = parse_size(args.size)
    if args.interface not in available_interfaces():
        raise ConfigError(
            f"--interface: unknown interface {args.interface!r}; expected one of "
            f"{', '.join(available_interfaces())}"
        )
    out = make_folder("--out", args.out)
    cm_path, curve = out / "control_model.json", out / "learning_curve.png"
    layout_path, log_path = out / "layout.toml", out / "task_log.jsonl"
    stages = Stages("demo", 4)
    stages(f"learning the module on {tls} TLs with {tls} agents")
    announce_compilation()
    t_learn = time.perf_counter()
    cm = sbc.learn(tls=tls, agents="multi", seed=seed, progress=True, curve=curve)
    learn_seconds = time.perf_counter() - t_learn
    sbc.save(cm, cm_path)
    stages("evaluating the control model exactly against the optimum")
    ev = sbc.evaluate(cm).as_dict()
    # The cell from the product, no hand-placed coordinates (its parts are larger than the
    # built-in layout's 12 mm pins, so the film shows them).
    stages("writing the cell's layout (sbc layout init)")
    sbc.layout_init(tls=tls, out=layout_path)
    gif = None if args.no_record else out / "assembly.gif"
    stages(f"running it on {args.interface}" + (f", recording {gif}" if gif else ""))
    recorder = (
        None if gif is None else Recorder(gif, width=width, height=height, camera=DEMO_CAMERA)
    )
    with parts_progress(cm.product.n_parts) as on_cycle:
        ran = sbc.run(cm, interface=args.interface, layout=layout_path, seed=seed,
                      record=recorder, on_cycle=on_cycle)  # fmt: skip
    atomic_write_text(log_path, ran.log_text())
    figures = ran.figures
    result: dict[str, Any] = {
        "tls": tls,
        "agents": "multi",
        "episodes": cm.learner.get("episodes"),
        "learn_seconds": learn_seconds,
        "success_probability": ev["success_probability"],
        "mean_cycles": ev["mean_cycles"],
        "optimal_mean_cycles": ev["optimal_mean_cycles"],
        "gap_percent": ev["gap_percent"],
        "assembled": ran.assembled,
        "cycles": figures["cycles"],
        "sim_seconds": figures["sim_seconds"],
        "realtime_factor": figures["realtime_factor"],
        "control_model": str(cm_path),
        "layout": str(layout_path),
        "learning_curve": str(curve),
        "task_log": str(log_path),
    }
    for key in ("record", "record_final"):
        if key in figures:
            result[key] = figures[key]
    return CommandResult(result, exit_code=0 if ran.assembled else 3)
