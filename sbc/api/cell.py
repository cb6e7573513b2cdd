"""Learning, evaluating and solving a cell; loading and saving control models."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

from sbc.kernel.errors import ConfigError, ControlModelError
from sbc.kernel.mdp import DEFAULT_MAX_CYCLES

if TYPE_CHECKING:
    from control_models import ControlModel
    from learning.config import Agents, LearnerConfig, Preset
    from sbc.kernel.product import Product
    from sbc.kernel.timing import CellTiming

#: c when neither the call nor the product file gives one: the paper's cell (the
#: module's file gives 3 too).
DEFAULT_TLS = 3
#: The robot of the time-aware model.
DEFAULT_ROBOT = "panda"


def product_and_tls(
    product: str | Path | Product | None,
    tls: int | None,
    name: str = "tls",
    layout: str | Path | None = None,
) -> tuple[Product, int]:
    """The product and c a call asks for: ``tls`` if given, else the ``layout`` file's
    own c (``sbc layout init`` records it), else the product file's ``[cell] tls`` (the
    built-in module's is 3), else :data:`DEFAULT_TLS`.

    Args:
        product: None (the paper's module), a TOML file or a Product.
        tls: c, or None for the layout's or the product's.
        name: How errors name ``tls`` (``--tls`` on the command line).
        layout: A layout file the call uses (its recorded c; loading it refuses another).
    """
    from sbc.kernel.product import Product, load_product, validate_tls

    if tls is None and layout is not None:
        from process_models.layout import recorded_tls

        tls = recorded_tls(layout)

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
    curve: str | Path | None = None,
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
        curve: Write the learning curve here (PNG, atomically; what ``sbc learn`` draws).
        **hyper: Further :class:`learning.config.LearnerConfig` fields (``steps``,
            ``episodes``, ``alpha``, ...).

    Returns:
        The control model; its ``metadata`` holds the exact evaluation and optimum.
    """
    from learning.first_compile import compile_if_cold
    from learning.pipeline import cell_optimum, finish
    from learning.trainer import Learner

    prod, c = product_and_tls(product, tls)
    timing = cell_timing(prod, c, objective, layout, robot)
    if objective == "time":
        hyper["objective"] = "time"
    config = learner_config(agents, preset, management, seed, **hyper)
    learner = Learner.create(prod, c, config, timing)
    compile_if_cold(learner)  # a first run of the sbc program compiles on two cores
    optimum = cell_optimum(learner)
    if progress:
        from tqdm import tqdm

        unit = "ep" if learner.unit == "episodes" else "step"
        with tqdm(
            total=learner.budget, unit=unit, unit_scale=True, leave=False, disable=None
        ) as bar:
            learner.train(progress=bar.update)
    else:
        learner.train()
    learned = finish(learner, optimum)
    if curve is not None:
        from learning.pipeline import curve_png
        from sbc.kernel.atomic import atomic_write_with

        png = curve_png(learner, optimum)
        atomic_write_with(curve, lambda fh: fh.write(png))
    return learned.control_model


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

    @property
    def gap_percent(self) -> float | None:
        """:attr:`gap` in percent of the optimum, as every command prints it
        (``gap_percent``)."""
        return None if self.gap is None else 100.0 * self.gap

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
    cm, source = as_model(model)
    return evaluate_on(cm, evaluation_timing(cm, objective, layout, robot, source), max_cycles)


def evaluate_on(
    cm: ControlModel, timing: CellTiming | None, max_cycles: int = DEFAULT_MAX_CYCLES
) -> Evaluation:
    """:func:`evaluate` on a given time-aware model (None: the cycles objective)."""
    from learning.evaluation import evaluate_strategy_exact, evaluate_strategy_timed

    if timing is not None:
        from learning.time_solver import time_optimum_if_feasible

        tev = evaluate_strategy_timed(cm.product, cm.tls, cm.strategy, timing, max_cycles)
        optimum = time_optimum_if_feasible(cm.product, cm.tls, timing)
        figures = {
            "belt": f"{timing.belt.mode}, {timing.belt.cycle_s:g} s per cycle",
            **tev.figures(optimum),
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
                      ev.figures(optimum))  # fmt: skip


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


def as_model(model: ControlModel | str | Path) -> tuple[ControlModel, str]:
    if isinstance(model, (str, Path)):
        return load(model), str(model)
    from control_models import ControlModel

    if not isinstance(model, ControlModel):
        raise ControlModelError(
            f"expected a ControlModel or a control-model file, got {type(model).__name__}"
        )
    return model, "control model"
