"""The complexity study: state counts, explored states and learning time against n, c
and the learner.

Reproduces and checks the paper's claims (Sections 3 and 4): with one agent and c TLs
the state space to analyse (and the learning time) grows like O(n^c), with c
coordinated agents like O(n), independent of c.

- :mod:`learning.study.grid`: what to run (products x c x learner x seeds), budgets,
  caps and the skipped cells;
- :mod:`learning.study.trial`: one task (exact solve or learning trial), a pure function
  of a JSON-able dict;
- :mod:`learning.study.backends`: where tasks run — ``concurrent.futures`` executors for
  this process, local processes, Ray;
- :mod:`learning.study.runner`: run a grid on an executor, collect the results document;
- :mod:`learning.study.analysis`: medians, growth exponents (explored Q-table rows, time,
  steps, episode length), the paper comparison;
- :mod:`learning.study.plots` and :mod:`learning.study.report`: PNG plots, Markdown table
  and ``results.json``.

Command line: ``sbc study complexity [--quick] [--out DIR] [--workers K]
[--backend local|ray|serial] [--address ADDR] [--seeds S]``.
"""

from __future__ import annotations

from learning.study.backends import (
    BACKENDS,
    LocalExecutor,
    RayExecutor,
    SerialExecutor,
    make_backend,
)
from learning.study.grid import GRIDS, LEARNERS, StudyGrid, full_grid, plan, quick_grid
from learning.study.report import write_report
from learning.study.runner import run_study
from learning.study.trial import run_task

__all__ = [
    "BACKENDS",
    "GRIDS",
    "LEARNERS",
    "LocalExecutor",
    "RayExecutor",
    "SerialExecutor",
    "StudyGrid",
    "full_grid",
    "make_backend",
    "plan",
    "quick_grid",
    "run_study",
    "run_task",
    "write_report",
]
