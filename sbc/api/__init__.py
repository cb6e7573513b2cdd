"""SBC from Python: the functions behind every command, with the command line's defaults.

``import sbc`` gives these names (loaded on first use, so the import stays fast)::

    import sbc

    cm = sbc.learn(tls=3, agents="multi", seed=1)   # a ControlModel, as `sbc learn` writes it
    ev = sbc.evaluate(cm)                           # exact: ev.gap, ev.mean_cycles, ...
    cm.save("cm.json")                              # byte for byte what `sbc learn --out` writes
    cm = sbc.load("cm.json")
    sbc.solve(tls=3)                                # the exact optimum: 52.5228... cycles
    sbc.run(cm, interface="kinematic")              # the robot carries it out: .assembled
    sbc.simulate([cm], strategies=["greedy"])       # the discrete-event line, side by side
    sbc.layout_init(product="P.toml", out="L.toml") # a layout for a product, checked
    sbc.layout_check("L.toml")                      # every taught point: .ok, .problems
    with sbc.view("L.toml") as shown: ...           # the layout in the browser: shown.url

A product is ``None`` (the paper's module), a TOML file or a :class:`sbc.kernel.product.Product`;
``tls=None`` takes the product file's ``[cell] tls``, else :data:`DEFAULT_TLS`. The
command line parses its flags and calls these functions, so the two cannot drift apart.
"""

from __future__ import annotations

from sbc.api.cell import (
    DEFAULT_ROBOT,
    DEFAULT_TLS,
    Evaluation,
    cell_timing,
    evaluate,
    evaluate_on,
    evaluation_timing,
    learn,
    learner_config,
    load,
    product_and_tls,
    save,
    solve,
)
from sbc.api.layouts import LayoutView, layout_check, layout_init, view
from sbc.api.line import BUILTIN_STRATEGIES, Simulation, simulate
from sbc.api.running import Run, run, run_on
from sbc.kernel.mdp import DEFAULT_MAX_CYCLES

__all__ = [
    "BUILTIN_STRATEGIES",
    "DEFAULT_MAX_CYCLES",
    "DEFAULT_ROBOT",
    "DEFAULT_TLS",
    "Evaluation",
    "LayoutView",
    "Run",
    "Simulation",
    "cell_timing",
    "evaluate",
    "evaluate_on",
    "evaluation_timing",
    "layout_check",
    "layout_init",
    "learn",
    "learner_config",
    "load",
    "product_and_tls",
    "run",
    "run_on",
    "save",
    "simulate",
    "solve",
    "view",
]
