"""Running a control model on a robot interface (``sbc run``)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sbc.api.cell import DEFAULT_ROBOT, as_model

if TYPE_CHECKING:
    from control_models import ControlModel
    from interfaces.recording import Recorder
    from sbc.kernel.contracts import AbstractProcessModel, Interface, RunObserver
    from sbc.kernel.runtime import RunResult


@dataclass(frozen=True)
class Run:
    """A finished run of a control model on a robot interface.

    Attributes:
        result: The runtime's :class:`sbc.kernel.runtime.RunResult` (assembled, cycles, task
            log, deviations, simulated and wall seconds).
        figures: What ``sbc run`` prints: the result's summary, the deviations and,
            where the backend measures them, mount accuracy and collisions.
    """

    result: RunResult
    figures: dict[str, Any]

    @property
    def assembled(self) -> bool:
        return bool(self.result.assembled)

    def log_text(self) -> str:
        """The task log as JSON lines (``sbc run --log``)."""
        from interfaces.reports import task_log_text

        return task_log_text(self.result.log)


def run(
    model: ControlModel | str | Path,
    *,
    interface: str = "pybullet",
    layout: str | Path | None = None,
    robot: str = DEFAULT_ROBOT,
    seed: int = 1,
    max_cycles: int | None = None,
    observers: Sequence[Any] = (),
    on_cycle: Callable[[int, tuple[int, ...], int], None] | None = None,
    record: str | Path | Recorder | None = None,
    **options: Any,
) -> Run:
    """Run a control model on a robot interface: its tasks become the process model's
    collision-checked trajectories, executed by the backend.

    Args:
        model: A control model or its file.
        interface: A registered backend: ``"pybullet"`` (default), ``"kinematic"``,
            ``"opcua"`` or a plugin.
        layout: The cell layout TOML (None: the built-in layout).
        robot: ``"panda"``, ``"ur5"`` or a robot TOML.
        seed: Seed of the belt's part feed.
        max_cycles: Cap on belt cycles (None: the runtime's).
        observers: Run observers (a recorder, a viewer), called as the run goes.
        on_cycle: Called after every cycle with ``(cycle, state, action)``.
        record: A film of the run: its path (``.gif``, ``.webp``, ``.mp4``; default
            size, camera and speed) or an :class:`interfaces.recording.Recorder`; the
            film and its final picture are written when the run ends, and
            ``figures["record"]``, ``["record_final"]`` name them.
        **options: Backend options (``gui=True``; OPC UA ``endpoint``, ``user``, ...).
    """
    from interfaces import create_interface
    from process_models import ProcessModel
    from sbc.kernel.feed import check_seed
    from sbc.kernel.runtime import DEFAULT_MAX_CYCLES as RUN_CYCLES

    check_seed(seed, "seed")
    cm, _ = as_model(model)
    pm = ProcessModel.create(cm.product, cm.tls, robot=robot, layout_path=layout)
    cell = pm.cell_spec()
    iface = create_interface(
        interface,
        product=pm.product,
        cell=cell,
        robot=pm.robot_spec(),
        motion=pm.motion_model(),
        **options,
    )
    recorder = _recorder(record)
    if recorder is not None:
        recorder.check(iface)  # before anything runs
        recorder.set_parts(cm.product.n_parts)
        observers = [recorder, *observers]  # first: it attaches after the reset
    return run_on(cm, pm, iface, seed=seed, max_cycles=max_cycles or RUN_CYCLES,
                  observers=observers, on_cycle=on_cycle,
                  inside=None if recorder is None else recorder.finish)  # fmt: skip


def _recorder(record: str | Path | Recorder | None) -> Recorder | None:
    if record is None:
        return None
    from interfaces.recording import Recorder

    return record if isinstance(record, Recorder) else Recorder(record)


def run_on(
    cm: ControlModel,
    pm: AbstractProcessModel,
    iface: Interface,
    *,
    seed: int,
    max_cycles: int,
    observers: Sequence[RunObserver] = (),
    on_cycle: Callable[[int, tuple[int, ...], int], None] | None = None,
    inside: Callable[[], Any] | None = None,
) -> Run:
    """:func:`run` on a built process model and interface (connected and closed here).

    ``inside`` is called with the interface still open after the run (a recorder
    finishing its film); its mapping joins the figures.
    """
    from interfaces.reports import (
        accuracy_report,
        collision_report,
        grasp_report,
        tracking_report,
    )
    from sbc.kernel.runtime import run as run_model

    figures: dict[str, Any] = {}
    with iface:
        result = run_model(cm, pm, iface, seed=seed, max_cycles=max_cycles,
                           on_cycle=on_cycle, observers=observers)  # fmt: skip
        figures.update(result.summary())
        figures["deviations"] = len(result.deviations)
        cell = pm.cell_spec()
        figures.update(accuracy_report(iface, cell, cm.product.n_parts))
        figures.update(collision_report(iface, cell))
        figures.update(tracking_report(iface))
        figures.update(grasp_report(iface))
        if inside is not None:
            figures.update(inside())
    return Run(result, figures)
