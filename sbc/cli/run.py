"""``sbc run``: execute a control model on a robot-cell interface until the module is built."""

from __future__ import annotations

import argparse
import contextlib
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sbc.cli._common import CommandResult, Stages, in_range, parts_progress, with_references
from sbc.cli._view import add_view_arguments, check_view_arguments
from sbc.kernel.atomic import Outputs
from sbc.kernel.errors import ConfigError
from sbc.kernel.feed import check_seed

if TYPE_CHECKING:
    from control_models import ControlModel
    from interfaces.recording import Recorder
    from interfaces.viewer.observer import ViewObserver
    from interfaces.viewer.scene import CellScene
    from process_models import ProcessModel
    from sbc.kernel.contracts import Interface, RunObserver
    from sbc.kernel.runtime import RunResult

HELP = "run a control model on an interface (pybullet simulation, kinematic dry run, ...)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags of ``sbc run``."""
    parser.add_argument("file", help="control-model JSON file (from 'sbc learn')")
    parser.add_argument(
        "--interface",
        default="pybullet",
        help="backend by registered name: pybullet (default), kinematic, or a plugin",
    )
    parser.add_argument(
        "--seed", type=int, default=1, help="seed of the belt's part feed (default 1)"
    )
    parser.add_argument(
        "--gui", action="store_true", help="open the PyBullet GUI (needs a display)"
    )
    rec = parser.add_argument_group("recording (--record)")
    rec.add_argument(
        "--record",
        metavar="OUT.gif",
        help="write a film of the run (.gif, .webp, or .mp4 with the extra 'video') and a PNG",
    )
    rec.add_argument("--size", metavar="WxH", help="frame size (default 640x480)")
    rec.add_argument("--fps", type=float, help="frames per second of the film (default 10)")
    rec.add_argument(
        "--record-speed",
        type=float,
        metavar="X",
        help="playback speed, a multiple of simulated time (default 4)",
    )
    rec.add_argument(
        "--camera",
        help="camera view: cell (default), station, belt, work (belt and station close), top",
    )
    rec.add_argument("--camera-eye", metavar="X,Y,Z", help="explicit camera position [m]")
    rec.add_argument("--camera-target", metavar="X,Y,Z", help="the point it looks at [m]")
    rec.add_argument(
        "--no-overlay", action="store_true", help="no cycle/action/task text on the frames"
    )
    parser.add_argument("--max-cycles", type=int, default=None, help="cap on belt cycles")
    parser.add_argument("--robot", default="panda", help="robot: panda, ur5 or a robot TOML file")
    parser.add_argument("--layout", default=None, help="cell layout TOML (default: built-in)")
    parser.add_argument(
        "--log", metavar="FILE", help="also write the task log (JSON lines; - for stdout)"
    )
    add_view_arguments(parser)
    # Backend options of --interface opcua (docs/opcua.md); the password is never a flag.
    opcua = parser.add_argument_group("OPC UA controller (--interface opcua)")
    opcua.add_argument("--endpoint", help="opc.tcp://HOST:PORT (default opc.tcp://127.0.0.1:4840)")
    opcua.add_argument("--user", help="user name (default $SBC_OPCUA_USER, else sbc)")
    opcua.add_argument(
        "--password-file", metavar="FILE", help="first line: password (default $SBC_OPCUA_PASSWORD)"
    )
    opcua.add_argument(
        "--call-timeout", type=float, metavar="S", help="seconds per call (default 5)"
    )
    opcua.add_argument(
        "--security", choices=["none", "sign-encrypt"], help="channel security (default none)"
    )
    opcua.add_argument(
        "--server-cert",
        metavar="FILE",
        help="trust this server certificate (DER/PEM; the server's --cert-dir holds it)",
    )
    opcua.add_argument(
        "--trust-dir", metavar="DIR", help="trust the server certificates in this folder"
    )
    opcua.add_argument(
        "--cert-dir",
        metavar="DIR",
        help="keep this client's certificate here (made on first use) for servers that "
        "trust client certificates",
    )


#: Exit code of a run that ended without the assembly (documented in the README).
EXIT_NOT_ASSEMBLED = 3


def execute(args: argparse.Namespace) -> dict[str, Any]:
    """Run the control model; returns the run's figures (exit code 3 if not assembled).

    Raises:
        SBCError subclasses for bad input (file, flags) and failures (interface, planning).
    """
    from interfaces import create_interface
    from sbc.kernel.runtime import DEFAULT_MAX_CYCLES

    # Every option is checked before anything is built, connected or reset.
    check_seed(args.seed, "--seed")
    max_cycles = DEFAULT_MAX_CYCLES if args.max_cycles is None else args.max_cycles
    in_range("--max-cycles", max_cycles)
    if args.gui and args.interface != "pybullet":
        raise ConfigError("--gui: only the pybullet interface has a GUI")
    check_view_arguments(args)
    robot_file = args.robot if args.robot.endswith(".toml") else None
    outs = Outputs(
        with_references([("FILE", args.file), ("--layout", args.layout), ("--robot", robot_file),
                         ("--password-file", getattr(args, "password_file", None)),
                         ("--server-cert", getattr(args, "server_cert", None))])
        + _certificate_files(args)
    )  # fmt: skip
    log_to_stdout = args.log == "-"
    if args.log and not log_to_stdout:
        outs.add("--log", args.log)
    recorder = _recorder(args)
    if recorder is not None:
        outs.add("--record", recorder.path)
        outs.add("--record (final picture)", recorder.summary_path)
    options: dict[str, Any] = {"gui": True} if args.gui else {}
    options.update(_opcua_options(args))

    cm = _load_control_model(args.file)
    from process_models import ProcessModel

    stages = Stages("run", 2)
    stages(f"building the cell: robot {args.robot}, {args.layout or 'built-in layout'}, "
           f"interface {args.interface}")  # fmt: skip
    pm = ProcessModel.create(cm.product, cm.tls, robot=args.robot, layout_path=args.layout)
    if args.layout is None:
        _check_built_in_layout(args, cm, pm)
    cell = pm.cell_spec()
    iface = create_interface(
        args.interface,
        product=pm.product,
        cell=cell,
        robot=pm.robot_spec(),
        motion=pm.motion_model(),
        **options,
    )
    if recorder is not None:
        recorder.check(iface)  # before anything runs
        recorder.set_parts(cm.product.n_parts)
    scene = viewer = None
    try:
        observers: list[RunObserver] = []
        if getattr(args, "view", False):
            scene, viewer = _start_view(args, cm, pm, iface)
            observers.append(viewer)
        stages(
            f"running until the {cm.product.n_parts} parts are mounted (at most {max_cycles:,} "
            "cycles)"
        )
        result, figures = _run_and_write(
            args, cm, pm, iface, outs, recorder, max_cycles, observers, log_to_stdout
        )
        if scene is not None:
            from sbc.cli._view import hold

            done = "assembled" if result.assembled else "not assembled"
            hold(args, scene, f"run over ({done} after {result.cycles} cycles)")
    finally:
        if viewer is not None:
            viewer.close()
        if scene is not None:
            scene.close()
    return CommandResult(figures, exit_code=0 if result.assembled else EXIT_NOT_ASSEMBLED)


def _recorder(args: argparse.Namespace) -> Recorder | None:
    """The recorder the flags ask for (None without --record); every flag checked."""
    flags = {
        "--size": getattr(args, "size", None),
        "--fps": getattr(args, "fps", None),
        "--record-speed": getattr(args, "record_speed", None),
        "--camera": getattr(args, "camera", None),
        "--camera-eye": getattr(args, "camera_eye", None),
        "--camera-target": getattr(args, "camera_target", None),
    }
    if getattr(args, "no_overlay", False):
        flags["--no-overlay"] = True
    if not args.record:
        given = [k for k, v in flags.items() if v is not None]
        if given:
            raise ConfigError(f"{', '.join(given)}: only with --record")
        return None
    from interfaces import recording as r

    width, height = r.parse_size(args.size) if args.size else r.DEFAULT_SIZE
    camera = r.camera_of(args.camera, args.camera_eye, args.camera_target)
    return r.Recorder(
        args.record,
        width=width,
        height=height,
        fps=r.DEFAULT_FPS if args.fps is None else args.fps,
        speed=r.DEFAULT_SPEEDUP if args.record_speed is None else args.record_speed,
        camera=camera,
        overlay=not args.no_overlay,
    )


def _start_view(
    args: argparse.Namespace, cm: ControlModel, pm: ProcessModel, iface: Interface
) -> tuple[CellScene, ViewObserver]:
    """The viewer of ``sbc run --view``: serve the scene, wait for a browser."""
    from interfaces.viewer.observer import ViewObserver
    from sbc.cli._view import interruptible, say, start_scene

    n = cm.product.n_parts
    title = f"{cm.product.name}: {Path(args.file).name}"
    scene = start_scene(args, pm.cell_spec(), pm.robot_spec(), pm.motion_model(), n, title)
    viewer = ViewObserver(scene, n, args.view_speed, title=title)
    say(args, f"waiting for a browser on {scene.url} to start the run (Ctrl-C stops)")
    with interruptible():
        scene.wait_for_client()
    return scene, viewer


def _run_and_write(
    args: argparse.Namespace,
    cm: ControlModel,
    pm: ProcessModel,
    iface: Interface,
    outs: Outputs,
    recorder: Recorder | None,
    max_cycles: int,
    observers: list[RunObserver],
    log_to_stdout: bool,
) -> tuple[RunResult, dict[str, Any]]:
    """Run, then write the log and the recording (all or none)."""
    from sbc.api import run_on

    with outs.commit() as stage:  # the log and the recording, all or none
        with parts_progress(cm.product.n_parts) as on_cycle:
            # The recorder first: it attaches when the run starts, after the reset.
            ran = run_on(
                cm,
                pm,
                iface,
                seed=args.seed,
                max_cycles=max_cycles,
                on_cycle=on_cycle,
                observers=[recorder, *observers] if recorder is not None else observers,
                inside=(lambda: recorder.finish(stage)) if recorder is not None else None,
            )
        figures = dict(ran.figures)
        if log_to_stdout:
            sys.stdout.write(ran.log_text())  # before the key: value lines
        elif args.log:
            stage.text(args.log, ran.log_text())
            figures["log"] = args.log
    return ran.result, figures


def _opcua_options(args: argparse.Namespace) -> dict[str, Any]:
    """The OPC UA flags that were given, as backend options (only for --interface opcua)."""
    flags = {
        "endpoint": ("--endpoint", getattr(args, "endpoint", None)),
        "user": ("--user", getattr(args, "user", None)),
        "password_file": ("--password-file", getattr(args, "password_file", None)),
        "timeout_s": ("--call-timeout", getattr(args, "call_timeout", None)),
        "security": ("--security", getattr(args, "security", None)),
        "server_cert": ("--server-cert", getattr(args, "server_cert", None)),
        "trust_dir": ("--trust-dir", getattr(args, "trust_dir", None)),
        "cert_dir": ("--cert-dir", getattr(args, "cert_dir", None)),
    }
    given = {key: value for key, (_, value) in flags.items() if value is not None}
    if given and args.interface != "opcua":
        names = ", ".join(flags[key][0] for key in given)
        raise ConfigError(f"{names}: only for --interface opcua")
    return given


def _certificate_files(args: argparse.Namespace) -> list[tuple[str, str | Path | None]]:
    """The certificates of ``--trust-dir`` and ``--cert-dir`` (this client's, made there
    on first use): inputs no output may replace."""
    out: list[tuple[str, str | Path | None]] = []
    trust = getattr(args, "trust_dir", None)
    if trust is not None and Path(trust).is_dir():
        with contextlib.suppress(OSError):
            out += [(f"a certificate of --trust-dir {trust}", p) for p in Path(trust).iterdir()
                    if p.is_file()]  # fmt: skip
    own = getattr(args, "cert_dir", None)
    if own is not None:
        from interfaces.opcua.security import CERT_FILES

        out += [(f"--cert-dir {own}", Path(own) / name) for name in CERT_FILES["client"]]
    return out


def _load_control_model(path: str) -> ControlModel:
    from control_models import load_control_model

    return load_control_model(path)


def _check_built_in_layout(args: argparse.Namespace, cm: ControlModel, pm: ProcessModel) -> None:
    """The built-in layout is made for the paper's module; for another product, plan
    every Pick&Place in it before the run (a part that collides at the station would
    otherwise stop the run many cycles in).

    Raises:
        ConfigError: naming the product, the first Pick&Place that fails, and the layout
            to write instead.
    """
    from process_models.layout_init import dry_assembly
    from sbc.kernel.product import load_product

    if cm.product == load_product(None)[0]:
        return
    problem = dry_assembly(pm)
    if problem:
        raise ConfigError(
            f"{args.file}: product {cm.product.name!r} has no --layout, and the built-in "
            f"layout (the paper's module) does not fit it ({problem}); write one with: "
            f"sbc layout init --product PRODUCT.toml --tls {cm.tls} --out LAYOUT.toml, then "
            "sbc run ... --layout LAYOUT.toml"
        )
