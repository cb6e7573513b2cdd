"""SBC from Python: the functions behind every command, with the command line's defaults.

``import sbc`` gives these names (loaded on first use, so the import stays fast)::

    import sbc

    cm = sbc.learn(tls=3, agents="multi", seed=1)   # a ControlModel, as `sbc learn` writes it
    ev = sbc.evaluate(cm)                           # exact: ev.gap, ev.mean_cycles, ...
    cm.save("cm.json")                              # byte for byte what `sbc learn --out` writes
    cm = sbc.load("cm.json")
    sbc.solve(tls=3)                                # the exact optimum: 52.5228... cycles

A product is ``None`` (the paper's module), a TOML file or a :class:`sbc.kernel.product.Product`;
``tls=None`` takes the product file's ``[cell] tls``, else :data:`DEFAULT_TLS`. The
command line parses its flags and calls these functions, so the two cannot drift apart.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

from sbc.kernel.errors import ConfigError, ControlModelError
from sbc.kernel.mdp import DEFAULT_MAX_CYCLES

if TYPE_CHECKING:
    from control_models import ControlModel
    from learning.config import Agents, LearnerConfig, Preset
    from sbc.kernel.contracts import Interface, ProcessModel, RunObserver
    from sbc.kernel.product import Product
    from sbc.kernel.runtime import RunResult
    from sbc.kernel.timing import CellTiming

#: c when neither the call nor the product file gives one: the paper's cell (the
#: module's file gives 3 too).
DEFAULT_TLS = 3
#: The robot of the time-aware model.
DEFAULT_ROBOT = "panda"


def product_and_tls(
    product: str | Path | Product | None, tls: int | None, name: str = "tls"
) -> tuple[Product, int]:
    """The product and c a call asks for: ``tls`` if given, else the product file's own
    ``[cell] tls`` (the built-in module's is 3), else :data:`DEFAULT_TLS`.

    Args:
        product: None (the paper's module), a TOML file or a Product.
        tls: c, or None for the product's.
        name: How errors name ``tls`` (``--tls`` on the command line).
    """
    from sbc.kernel.product import Product, load_product, validate_tls

    cell = None
    if isinstance(product, Product):
        prod = product
    else:
        prod, cell = load_product(product)
    if tls is not None:
        return prod, validate_tls(tls, name)
    return prod, cell.tls if cell is not None else DEFAULT_TLS


def cell_timing(
    product: Product,
    tls: int,
    objective: str | None = "cycles",
    layout: str | Path | None = None,
    robot: str | None = None,
) -> CellTiming | None:
    """The time-aware model the objective asks for (None for cycles): the layout's belt
    clock and the process model's task times.

    Raises:
        ConfigError: for ``layout`` or ``robot`` with the cycles objective.
    """
    if objective not in (None, "cycles", "time"):
        raise ConfigError(f"objective: expected 'cycles' or 'time', got {objective!r}")
    if objective != "time":
        given = [f"--{f}" for f, v in (("layout", layout), ("robot", robot)) if v is not None]
        if given:
            raise ConfigError(
                f"{', '.join(given)}: only with --objective time (the paper's model has no time)"
            )
        return None
    from process_models import ProcessModel
    from process_models.timing import cell_timing as timing_of

    pm = ProcessModel.create(
        product, tls, robot=robot or DEFAULT_ROBOT, layout_path=None if layout is None else layout
    )
    return timing_of(pm)


def learner_config(
    agents: str = "single",
    preset: str | None = None,
    management: str | None = None,
    seed: int = 1,
    **fields: Any,
) -> LearnerConfig:
    """The learner config of a call: the preset is the paper's when the paper's scheme
    (``management="paper"``, ``"index"`` or ``"value"``) or one of its hyper-parameters
    is asked for, else SBC's (see :class:`learning.config.LearnerConfig`)."""
    from learning.config import PAPER_ONLY, LearnerConfig

    management = {"paper": "index"}.get(management or "", management)
    paper = management in ("index", "value") or any(
        k in PAPER_ONLY and v not in (None, False) for k, v in fields.items()
    )
    kw = {k: v for k, v in fields.items() if v is not None}
    if management is not None:
        kw["management"] = management
    # LearnerConfig checks both names (a ConfigError naming a bad one).
    return LearnerConfig(
        agents=cast("Agents", agents),
        preset=cast("Preset", preset or ("paper" if paper else "sbc")),
        seed=seed,
        **kw,
    )


def learn(
    product: str | Path | Product | None = None,
    tls: int | None = None,
    *,
    agents: str = "single",
    preset: str | None = None,
    management: str | None = None,
    objective: str = "cycles",
    layout: str | Path | None = None,
    robot: str | None = None,
    seed: int = 1,
    progress: bool = False,
    **hyper: Any,
) -> ControlModel:
    """Learn a strategy for a cell and write it down as a control model.

    Args:
        product: The product (None: the paper's module; a TOML file; a Product).
        tls: Transfer locations c.
        agents: ``"single"`` (one agent) or ``"multi"`` (c agents and a management).
        preset: ``"sbc"`` (default) or ``"paper"`` (the paper's Q-learning).
        management: c agents: ``"defer"`` (default), ``"paper"`` or ``"value"``.
        objective: ``"cycles"`` (the paper's) or ``"time"`` (seconds per module).
        layout: ``objective="time"``: the cell layout TOML (None: the built-in one).
        robot: ``objective="time"``: ``"panda"`` (default), ``"ur5"`` or a robot TOML.
        seed: The one seed of the run.
        progress: Show a progress bar on stderr.
        **hyper: Further :class:`learning.config.LearnerConfig` fields (``steps``,
            ``episodes``, ``alpha``, ...).

    Returns:
        The control model; its ``metadata`` holds the exact evaluation and optimum.
    """
    from learning.pipeline import cell_optimum, finish
    from learning.trainer import Learner

    prod, c = product_and_tls(product, tls)
    timing = cell_timing(prod, c, objective, layout, robot)
    if objective == "time":
        hyper["objective"] = "time"
    config = learner_config(agents, preset, management, seed, **hyper)
    learner = Learner.create(prod, c, config, timing)
    optimum = cell_optimum(learner)
    if progress:
        from tqdm import tqdm

        unit = "ep" if learner.unit == "episodes" else "step"
        with tqdm(total=learner.budget, unit=unit, unit_scale=True, leave=False) as bar:
            learner.train(progress=bar.update)
    else:
        learner.train()
    return finish(learner, optimum).control_model


@dataclass(frozen=True)
class Evaluation:
    """The exact figures of a strategy (policy evaluation on the known model).

    Attributes:
        objective: ``"cycles"`` or ``"time"``.
        tls: c of the cell.
        max_cycles: The cycle cap of an episode.
        success_probability: That an episode completes the module within the cap.
        mean_cycles: Expected cycles of the completed episodes.
        mean_seconds: Expected seconds per module (time objective; else None).
        optimum: The exact optimum (cycles or seconds; None beyond the solver's reach).
        gap: ``mean / optimum - 1``; None for a strategy that can fail.
        forbidden_probability: That the strategy picks a forbidden action.
        missing_probability: That it meets a state missing from its table.
        truncated_probability: That an episode reaches the cap.
        reachable_states: States the strategy can reach.
    """

    objective: str
    tls: int
    max_cycles: int
    success_probability: float
    mean_cycles: float
    mean_seconds: float | None
    optimum: float | None
    gap: float | None
    forbidden_probability: float
    missing_probability: float
    truncated_probability: float
    reachable_states: int
    figures: dict[str, Any]

    def as_dict(self) -> dict[str, Any]:
        """What ``sbc evaluate`` prints."""
        head: dict[str, Any] = {"method": "exact"}
        if self.objective == "time":
            head["objective"] = "time"
        head["tls"] = self.tls
        return {
            **head,
            **({"belt": self.figures["belt"]} if "belt" in self.figures else {}),
            "max_cycles": self.max_cycles,
            "reachable_states": self.reachable_states,
            "forbidden_probability": self.forbidden_probability,
            "missing_probability": self.missing_probability,
            "truncated_probability": self.truncated_probability,
            **{k: v for k, v in self.figures.items() if k != "belt"},
        }


def _recorded_timing(cm: ControlModel, source: str) -> CellTiming | None:
    from sbc.kernel.errors import CellError
    from sbc.kernel.timing import CellTiming

    recorded = cm.metadata.get("timing")
    if recorded is None:
        return None
    try:
        timing = CellTiming.from_dict(recorded, f"{source}: field 'metadata.timing'")
    except CellError as exc:
        raise ControlModelError(str(exc)) from None
    if timing.tls != cm.tls or timing.n_parts != cm.product.n_parts:
        raise ControlModelError(f"{source}: field 'metadata.timing' is for another cell")
    return timing


def evaluation_timing(
    cm: ControlModel,
    objective: str | None = None,
    layout: str | Path | None = None,
    robot: str | None = None,
    source: str = "control model",
) -> CellTiming | None:
    """The time-aware model to evaluate ``cm`` on: the one it was learned on (recorded
    in its file), another (``objective="time"`` with a layout or robot), or none."""
    if layout or robot or (objective == "time" and "timing" not in cm.metadata):
        return cell_timing(cm.product, cm.tls, objective, layout, robot)
    if objective == "cycles" or objective is None and "timing" not in cm.metadata:
        return None
    return _recorded_timing(cm, source)


def evaluate(
    model: ControlModel | str | Path,
    *,
    objective: str | None = None,
    layout: str | Path | None = None,
    robot: str | None = None,
    max_cycles: int = DEFAULT_MAX_CYCLES,
) -> Evaluation:
    """Evaluate a control model exactly (no sampling) against the cell's optimum.

    Args:
        model: A control model or its file.
        objective: None: the objective it was learned with; ``"cycles"`` or ``"time"``.
        layout: A layout for the time objective (None: the recorded or built-in one).
        robot: A robot for the time objective.
        max_cycles: The cycle cap of an episode.
    """
    cm, source = _as_model(model)
    return evaluate_on(cm, evaluation_timing(cm, objective, layout, robot, source), max_cycles)


def evaluate_on(
    cm: ControlModel, timing: CellTiming | None, max_cycles: int = DEFAULT_MAX_CYCLES
) -> Evaluation:
    """:func:`evaluate` on a given time-aware model (None: the cycles objective)."""
    from learning.evaluation import evaluate_strategy_exact, evaluate_strategy_timed
    from learning.report import exact_figures, timed_figures

    if timing is not None:
        from learning.time_solver import time_optimum_if_feasible

        tev = evaluate_strategy_timed(cm.product, cm.tls, cm.strategy, timing, max_cycles)
        optimum = time_optimum_if_feasible(cm.product, cm.tls, timing)
        figures = {
            "belt": f"{timing.belt.mode}, {timing.belt.cycle_s:g} s per cycle",
            **timed_figures(tev, optimum),
        }
        return Evaluation("time", cm.tls, max_cycles, tev.success_probability, tev.mean_cycles,
                          tev.mean_seconds, optimum, tev.gap(optimum), tev.forbidden_probability,
                          tev.missing_probability, tev.truncated_probability,
                          tev.reachable_states, figures)  # fmt: skip
    from learning.solver import optimum_if_feasible

    ev = evaluate_strategy_exact(cm.product, cm.tls, cm.strategy, max_cycles)
    optimum = optimum_if_feasible(cm.product, cm.tls)
    return Evaluation("cycles", cm.tls, max_cycles, ev.success_probability, ev.mean_cycles, None,
                      optimum, ev.gap(optimum), ev.forbidden_probability, ev.missing_probability,
                      ev.truncated_probability, ev.reachable_states,
                      exact_figures(ev, optimum))  # fmt: skip


def solve(
    product: str | Path | Product | None = None,
    tls: int | None = None,
    *,
    objective: str = "cycles",
    layout: str | Path | None = None,
    robot: str | None = None,
) -> float:
    """The exact optimum of a cell: minimal expected cycles (or seconds) per module."""
    prod, c = product_and_tls(product, tls)
    timing = cell_timing(prod, c, objective, layout, robot)
    if timing is not None:
        from learning.time_solver import solve_time

        return float(solve_time(prod, c, timing).optimal_mean_seconds)
    from learning.solver import solve as solve_cycles

    return float(solve_cycles(prod, c).optimal_mean_cycles)


def load(path: str | Path) -> ControlModel:
    """Load a control-model file (strict JSON, validated against its product)."""
    from control_models import load_control_model

    return load_control_model(path)


def save(model: ControlModel, path: str | Path) -> None:
    """Write a control model atomically (the bytes ``sbc learn --out`` writes)."""
    from control_models import save_control_model

    save_control_model(model, path)


def _as_model(model: ControlModel | str | Path) -> tuple[ControlModel, str]:
    if isinstance(model, (str, Path)):
        return load(model), str(model)
    from control_models import ControlModel

    if not isinstance(model, ControlModel):
        raise ControlModelError(
            f"expected a ControlModel or a control-model file, got {type(model).__name__}"
        )
    return model, "control model"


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
        **options: Backend options (``gui=True``; OPC UA ``endpoint``, ``user``, ...).
    """
    from interfaces import create_interface
    from process_models import ProcessModel
    from sbc.kernel.feed import check_seed
    from sbc.kernel.runtime import DEFAULT_MAX_CYCLES as RUN_CYCLES

    check_seed(seed, "seed")
    cm, _ = _as_model(model)
    pm = ProcessModel.create(cm.product, cm.tls, robot=robot, layout_path=layout)
    cell = pm.cell_spec()
    iface = create_interface(
        interface, product=pm.product, cell=cell, robot=pm.robot_spec(), **options
    )
    return run_on(cm, pm, iface, seed=seed, max_cycles=max_cycles or RUN_CYCLES,
                  observers=observers, on_cycle=on_cycle)  # fmt: skip


def run_on(
    cm: ControlModel,
    pm: ProcessModel,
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
    from interfaces.reports import accuracy_report, collision_report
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
        if inside is not None:
            figures.update(inside())
    return Run(result, figures)
