"""SBC: Simulation-Based Control of jointed-arm robot cells.

``import sbc`` is the front door (:mod:`sbc.api`, loaded on first use so that the
import stays fast)::

    import sbc

    cm = sbc.learn(tls=3, agents="multi", seed=1)
    print(sbc.evaluate(cm).gap)

The subpackages are the kernel every layer shares (product, the cell MDP, contracts,
runtime); :mod:`sbc.cli` is the command line.
"""

from __future__ import annotations

from typing import Any

#: The names ``import sbc`` exposes (from :mod:`sbc.api`).
__all__ = [
    "DEFAULT_MAX_CYCLES",
    "DEFAULT_TLS",
    "Evaluation",
    "LayoutView",
    "Run",
    "Simulation",
    "__version__",
    "evaluate",
    "layout_check",
    "layout_init",
    "learn",
    "load",
    "run",
    "save",
    "simulate",
    "solve",
    "view",
]


def __getattr__(name: str) -> Any:
    if name == "__version__":  # importlib.metadata costs a tenth of a second: on demand
        from importlib import metadata

        try:
            return metadata.version("sbc")
        except metadata.PackageNotFoundError:  # a source tree that was not installed
            return "0+unknown"
    if name in __all__:
        from sbc import api

        return getattr(api, name)
    raise AttributeError(f"module 'sbc' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
