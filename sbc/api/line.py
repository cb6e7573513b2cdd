"""Strategies in the discrete-event model of the line (``sbc simulate``)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sbc.api.cell import DEFAULT_ROBOT, as_model, product_and_tls
from sbc.kernel.errors import ConfigError
from sbc.kernel.ranges import Range

if TYPE_CHECKING:
    import numpy as np

    from control_models import ControlModel
    from line_models import Line
    from line_models.config import LineConfig
    from sbc.kernel.mdp import StateSpace
    from sbc.kernel.product import Product
    from sbc.kernel.timing import CellTiming

    #: A strategy as the line asks it: a state vector -> the action.
    Policy = Callable[[tuple[int, ...]], int]

#: Simulated hours: up to a year.
HOURS = Range(0, 24 * 366, "h", open_low=True)

#: Strategies that need no file: the greedy rule, the cycle- and the time-optimal one.
BUILTIN_STRATEGIES = ("greedy", "cycle-optimal", "time-optimal")


@dataclass(frozen=True)
class Simulation:
    """Strategies run side by side on the same line, with the same seed.

    Attributes:
        figures: What ``sbc simulate`` prints: the line's settings, then per strategy
            (keys prefixed ``label.`` when there are several) the simulated figures and
            the time-aware model's exact long run where it applies.
        runs: ``(label, line)`` per strategy, in order (the lines keep their records
            when the simulation was asked to record).
        title: A title for plots of the runs.
    """

    figures: dict[str, Any]
    runs: tuple[tuple[str, Line], ...]
    title: str
    hours: float

    def png(self) -> bytes:
        """A PNG of the runs (needs ``record=True``): output, buffer, robot."""
        from line_models.plots import line_png

        return line_png(list(self.runs), self.hours, self.title)


def labels_of(models: Sequence[ControlModel | str | Path], strategies: Sequence[str]) -> list[str]:
    """One label per strategy: a file's stem (``-2``, ``-3`` for repeats), ``model-k`` for
    a control-model object, then the built-in strategies' names.

    Raises:
        ConfigError: for a built-in strategy given twice.
    """
    labels: list[str] = []
    for k, m in enumerate(models, 1):
        stem = Path(m).stem if isinstance(m, (str, Path)) else f"model-{k}"
        label, j = stem, 2
        while label in labels:
            label, j = f"{stem}-{j}", j + 1
        labels.append(label)
    for name in strategies:
        if name not in BUILTIN_STRATEGIES:
            raise ConfigError(f"strategy {name!r}: expected one of {', '.join(BUILTIN_STRATEGIES)}")
        if name in labels:
            raise ConfigError(f"--strategy {name}: given twice")
        labels.append(name)
    return labels


def simulate(
    models: Sequence[ControlModel | str | Path] = (),
    *,
    strategies: Sequence[str] = (),
    hours: float = 8.0,
    line: str | Path | None = None,
    layout: str | Path | None = None,
    robot: str = DEFAULT_ROBOT,
    seed: int = 1,
    product: str | Path | Product | None = None,
    tls: int | None = None,
    record: bool = False,
    labels: Sequence[str] | None = None,
    on_stage: Callable[[str], None] | None = None,
) -> Simulation:
    """Run control models and built-in strategies in the discrete-event line.

    Args:
        models: Control models or their files (all for the same product and cell).
        strategies: Built-in strategies too: ``"greedy"``, ``"cycle-optimal"``,
            ``"time-optimal"``.
        hours: Simulated hours.
        line: A line TOML (None: the paper's feed).
        layout: The cell layout TOML whose planned task times the line uses.
        robot: ``"panda"``, ``"ur5"`` or a robot TOML.
        seed: The one seed of the runs (every strategy meets the same parts).
        product: Without models: the product (None: the module); with models: not allowed.
        tls: Without models: c (None: the product file's).
        record: Keep the runs' records (for :meth:`Simulation.png`).
        labels: One label per strategy (None: see :func:`labels_of`).
        on_stage: Called with a few words as each stage of the work starts (planning,
            the strategies, each run): the command line prints them.

    Raises:
        ConfigError: for nothing to simulate, or models of different cells.
    """
    from line_models import load_line

    if not models and not strategies:
        raise ConfigError("nothing to simulate: give control-model files or --strategy NAME")
    hours = float(HOURS.check(hours, "hours", ConfigError))
    names = labels_of(models, strategies) if labels is None else list(labels)
    pairs = [as_model(m) for m in models]
    cms = [cm for cm, _ in pairs]
    if cms:
        if product is not None or tls is not None:
            raise ConfigError("--product, --tls: the control models say which product and cell")
        prod, c = cms[0].product, cms[0].tls
        for cm, source in pairs[1:]:
            if cm.product != prod or cm.tls != c:
                raise ConfigError(f"{source}: made for another product or cell than {pairs[0][1]}")
    else:
        prod, c = product_and_tls(product, tls)
    config = load_line(None if line is None else str(line), prod.n_parts)
    return _simulate(prod, c, config, cms, list(strategies), names, hours, seed, layout, robot,
                     record, on_stage or (lambda what: None))  # fmt: skip


def _simulate(
    product: Product,
    tls: int,
    config: LineConfig,
    cms: list[ControlModel],
    strategies: list[str],
    labels: list[str],
    hours: float,
    seed: int,
    layout: str | Path | None,
    robot: str,
    record: bool,
    stage: Callable[[str], None],
) -> Simulation:
    from line_models import Line, report
    from process_models import ProcessModel
    from process_models.timing import PlannedClock, cell_timing
    from sbc.kernel.feed import check_seed
    from sbc.kernel.mdp import state_space

    check_seed(seed, "--seed")
    stage("planning the robot's task times (robot, layout, every Pick&Place)")
    pm = ProcessModel.create(product, tls, robot=robot, layout_path=layout)
    timing = cell_timing(pm)
    stage("preparing the strategies" + (" (exact solvers)" if strategies else ""))
    policies = _policies(product, tls, timing, cms, strategies)
    space = state_space(product, tls)
    belt = f"{timing.belt.mode}, {timing.belt.cycle_s:g} s per cycle"
    figures: dict[str, Any] = {
        "line": config.name,
        "tls": tls,
        "belt": belt,
        "hours": hours,
        "seed": seed,
        "arrivals": config.arrivals.process,
        "buffer_capacity": config.buffer_capacity,
        "durations": config.durations,
    }
    runs = []
    reports = []
    prefix = len(labels) > 1
    for label, (policy, actions) in zip(labels, policies, strict=True):
        stage(f"simulating {hours:g} h of the line with {label}")
        clock = PlannedClock(pm) if config.durations == "planned" else None
        ln = Line(product, tls, timing, config, seed, clock, record=record)
        ln.run(policy, hours)
        rep = report(ln, hours).as_dict()
        reports.append((label, dict(rep)))
        for key in ("line", "hours", "seed", "belt", "durations", "buffer_capacity"):
            rep.pop(key)
        rep.update(_model_figures(space, actions, timing, config))
        figures.update({(f"{label}.{k}" if prefix else k): v for k, v in rep.items()})
        runs.append((label, ln))
    figures["summary"] = summary_line(reports)
    title = f"{config.name}: {product.name}, c = {tls}, {belt}, seed {seed}"
    return Simulation(figures, tuple(runs), title, hours)


def _policies(
    product: Product,
    tls: int,
    timing: CellTiming,
    cms: list[ControlModel],
    names: list[str],
) -> list[tuple[Policy, np.ndarray]]:
    """``(policy, dense actions)`` per strategy: models first, then built-ins."""
    import numpy as np

    from sbc.kernel.mdp import dense_actions, state_space

    space = state_space(product, tls)
    out: list[tuple[Policy, np.ndarray]] = []
    for cm in cms:
        out.append((cm.action_for, dense_actions(space, cm.strategy)))
    states = None
    for name in names:
        if name == "greedy":
            from control_models.baseline import GreedyStrategy
            from control_models.strategy import table_from_policy

            g = GreedyStrategy(product, tls)
            actions = dense_actions(space, table_from_policy(product, tls, g.action_for))
            out.append((g.action_for, actions))
            continue
        if name == "cycle-optimal":
            from learning.solver import solve

            actions = solve(product, tls).policy.ravel().astype(np.int64)
        else:
            from learning.time_solver import solve_time

            actions = solve_time(product, tls, timing).actions
        if states is None:
            states = space.states(np.arange(space.size))
        table = dict(zip(states, actions.tolist(), strict=True))
        out.append((table.__getitem__, actions))
    return out


def _model_figures(
    space: StateSpace, actions: np.ndarray, timing: CellTiming, config: LineConfig
) -> dict[str, Any]:
    """The time-aware model's exact long run of the strategy, where it describes the line
    (the paper's feed, table durations); else n/a."""
    if not config.exact_model_applies:
        return {"model_seconds_per_module": "n/a", "model_modules_per_hour": "n/a"}
    from learning.time_exact import long_run

    try:
        lr = long_run(space, actions, timing)
    except ValueError:  # the strategy can fail or lacks states: no long run
        return {"model_seconds_per_module": "n/a", "model_modules_per_hour": "n/a"}
    return {
        "model_seconds_per_module": lr.mean_seconds,
        "model_modules_per_hour": lr.modules_per_hour,
    }


def summary_line(reports: list[tuple[str, dict[str, Any]]]) -> str:
    """The runs in one line, best first: modules per hour, seconds per module and the
    robot's busy share of each, and whether the upstream buffer was ever used.

    Args:
        reports: ``(label, line report)`` per run (:func:`line_models.report`).
    """
    ranked = sorted(reports, key=lambda lr: -float(lr[1]["modules_per_hour"]))
    parts = [
        f"{label} {float(r['modules_per_hour']):.2f} modules/h "
        f"({float(r['seconds_per_module']):.1f} s per module, robot "
        f"{100 * float(r['robot_utilisation']):.0f} % busy)"
        for label, r in ranked
    ]
    text = ("best: " if len(parts) > 1 else "") + "; ".join(parts)
    if all(int(r["buffer_max_level"]) == 0 for _, r in reports):
        text += "; the upstream buffer was never used"
    return text
