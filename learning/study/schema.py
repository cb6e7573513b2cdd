"""The shape of a study's ``results.json``, checked before a replot touches it.

``sbc study complexity --replot FILE`` rebuilds tables and plots from a results file a
person may have edited. Every field the report reads is checked here first (type, range,
the grid's families and learners), so a bad edit is one line naming the field, and no
output is written.
"""

from __future__ import annotations

import math
from typing import Any

from learning.families import FAMILIES
from learning.study.grid import LEARNERS
from sbc.kernel.errors import ConfigError

FORMAT = "sbc.complexity-study/1"

_Spec = dict[str, tuple[Any, ...]]

_INT = (int,)
_NUM = (int, float)
_OPT_NUM = (int, float, type(None))
_OPT_INT = (int, type(None))

#: Fields of a cell record (cells, solves, trials and skipped records all carry them).
_CELL: _Spec = {
    "family": (str,),
    "n": _INT,
    "tls": _INT,
    "feasible": _INT,
    "env_states": _INT,
    "env_states_without_rules": _INT,
    "agent_states": _INT,
}
_SOLVE: _Spec = {**_CELL, "status": (str,)}
_TRIAL: _Spec = {
    **_CELL,
    "learner": (str,),
    "seed": _INT,
    "status": (str,),
}
_TRIAL_OK: _Spec = {
    "reached": (bool,),
    "budget_episodes": _INT,
    "episodes": _OPT_INT,
    "steps": _OPT_INT,
    "seconds": _OPT_NUM,
    "cpu_seconds": _OPT_NUM,
    "final_episodes": _INT,
    "final_steps": _INT,
    "final_success": _NUM,
    "final_mean_cycles": _OPT_NUM,
    "explored_states": (list,),
    "curve": (list,),
}
_GRID: _Spec = {
    "name": (str,),
    "parts": (dict,),
    "tls": (list,),
    "learners": (list,),
    "seeds": (list,),
    "epsilon": _NUM,
    "alpha": _NUM,
    "gamma": _NUM,
    "tolerance": _NUM,
    "first_checkpoint": _INT,
    "checkpoint_ratio": _NUM,
    "episodes_per_state": _INT,
    "min_episodes": _INT,
    "max_episodes": _INT,
}
_TOP: _Spec = {
    "format": (str,),
    "grid": (dict,),
    "machine": (dict,),
    "backend": (str,),
    "workers": _INT,
    "started": (str,),
    "wall_seconds": _NUM,
    "cells": (list,),
    "solves": (list,),
    "trials": (list,),
    "skipped": (list,),
}


def _fields(record: Any, spec: _Spec, where: str) -> dict[str, Any]:
    if not isinstance(record, dict):
        raise ConfigError(f"{where}: expected an object, got {type(record).__name__}")
    for key, types in spec.items():
        if key not in record:
            raise ConfigError(f"{where}: field {key!r} is missing")
        value = record[key]
        # bool is an int in Python; a count must not be True
        if (isinstance(value, bool) and bool not in types) or not isinstance(value, types):
            names = "/".join("null" if t is type(None) else t.__name__ for t in types)
            raise ConfigError(f"{where}: field {key!r}: expected {names}, got {str(value)[:40]!r}")
        if isinstance(value, float) and not math.isfinite(value):
            raise ConfigError(f"{where}: field {key!r}: expected a finite number, got {value}")
        if isinstance(value, int | float) and not isinstance(value, bool) and value < 0:
            raise ConfigError(
                f"{where}: field {key!r}: expected a non-negative number, got {value}"
            )
    return record


def _cell(record: dict[str, Any], where: str) -> None:
    if record["family"] not in FAMILIES:
        raise ConfigError(f"{where}.family: unknown family {str(record['family'])[:40]!r}")
    if not 1 <= record["n"] <= 64:
        raise ConfigError(f"{where}.n: expected 1..64 parts, got {record['n']}")
    if not 1 <= record["tls"] <= 8:
        raise ConfigError(f"{where}.tls: expected 1..8, got {record['tls']}")
    if record["feasible"] < 1 or record["env_states"] < 1 or record["agent_states"] < 1:
        raise ConfigError(f"{where}: state counts must be positive")


def check_results(doc: Any, source: str) -> dict[str, Any]:
    """``doc`` if it is a study results document the report can read.

    Raises:
        ConfigError: one line naming ``source``, the record and the field.
    """
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise ConfigError(f"{source} is not a study results file (format {FORMAT})")
    _fields(doc, _TOP, source)
    grid = _fields(doc["grid"], _GRID, f"{source}: grid")
    for fam, ns in grid["parts"].items():
        if (
            fam not in FAMILIES
            or not isinstance(ns, list)
            or not all(isinstance(n, int) and not isinstance(n, bool) and n >= 1 for n in ns)
        ):
            raise ConfigError(f"{source}: grid.parts: bad entry {str(fam)[:40]!r}")
    if not all(x in LEARNERS for x in grid["learners"]):
        raise ConfigError(f"{source}: grid.learners: expected some of {LEARNERS}")
    for name, spec in (("cells", _CELL), ("skipped", _CELL), ("solves", _SOLVE)):
        for i, rec in enumerate(doc[name]):
            where = f"{source}: {name}[{i}]"
            _cell(_fields(rec, spec, where), where)
            if name == "solves" and rec["status"] == "ok":
                _fields(rec, {"optimum": _NUM}, where)
    for i, rec in enumerate(doc["trials"]):
        where = f"{source}: trials[{i}]"
        _cell(_fields(rec, _TRIAL, where), where)
        if rec["learner"] not in LEARNERS:
            raise ConfigError(f"{where}.learner: expected one of {LEARNERS}")
        if rec["status"] != "ok":
            continue
        _fields(rec, _TRIAL_OK, where)
        rows = rec["explored_states"]
        if not rows or not all(isinstance(r, int) and not isinstance(r, bool) and r >= 0
                               for r in rows):  # fmt: skip
            raise ConfigError(f"{where}.explored_states: expected a list of row counts")
        for j, point in enumerate(rec["curve"]):
            if not isinstance(point, list) or not all(
                x is None or (isinstance(x, int | float) and math.isfinite(x)) for x in point
            ):
                raise ConfigError(f"{where}.curve[{j}]: expected a list of numbers")
    return doc
