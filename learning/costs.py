"""What the cost-based learners share: the problem as compiled constants, and how a
learned estimate becomes a decision.

The paper's learners maximise a discounted reward of 1 on completion. The default
learners (:mod:`learning.dyna`, :mod:`learning.deferral`) minimise the objective
itself: the expected cycles (or seconds, with the time objective) until the module is
complete, undiscounted, every step costing its duration. A forbidden action costs
:data:`FORBIDDEN_COST`, the paper's -inf as a finite sentinel that no average touches.

**Decisions by the management's preference, unless the data say otherwise.** Two
actions often differ by a tenth of a cycle while their estimates still carry noise of
that size. A learner that always took the smaller estimate would toss a coin between
them. Both default learners therefore start from the paper's management preference
(Pick&Place before None, the highest TL first: TL c leaves the cell next) and leave it
only where another action's estimate is better by more than ``z`` standard errors of the
two (a one-sided test). Where the learner has the evidence, it decides; where it does
not, it does what the paper's management would do.
"""

from __future__ import annotations

from typing import Any, NamedTuple, get_type_hints

import numpy as np
from numba import njit

#: Cost that marks a forbidden action (the paper's -inf as a finite sentinel).
FORBIDDEN_COST = 1e12
#: Successor code of "the module is complete" (value 0) in a learned model.
TERMINAL = -2
#: What a learner knows of mounting one part on one assembly: unknown, permitted,
#: forbidden (learned from its own tries, like the paper's -inf).
RULE_UNKNOWN, RULE_PERMITTED, RULE_FORBIDDEN = 0, 1, 2


class CostRun(NamedTuple):
    """The constants of a cost-based learning run (build with :func:`make_cost_run`).

    Fields: the problem (``prereq``, ``n``, ``c``, ``bits``), the cycle cap, and the
    belt clock of the time objective: ``seconds[first, completes, action, part]`` is a
    step's duration, ``shifts[...]`` its belt shifts (``first``: nothing mounted yet;
    ``part``: the part on the chosen TL). With ``timed`` False every step costs one
    cycle and shifts the belt once (the paper's model).
    """

    prereq: np.ndarray
    n: int
    c: int
    bits: int
    max_cycles: int
    timed: bool
    seconds: np.ndarray
    shifts: np.ndarray


def make_cost_run(**fields: Any) -> CostRun:
    """A :class:`CostRun` with every field cast to its declared type (one numba
    signature for every call)."""
    out: dict[str, Any] = {}
    for name, kind in get_type_hints(CostRun).items():
        v = fields[name]
        if kind is np.ndarray:
            dtype = np.float64 if name == "seconds" else np.int64
            out[name] = np.ascontiguousarray(v, dtype=dtype)
        else:
            out[name] = kind(v)
    return CostRun(**out)


@njit(cache=True, inline="always")
def rule_key(mask, part, n):  # noqa: ANN001
    """Key of "part ``part`` onto assembly ``mask``" in a learner's rule table (the
    paper's reduced state ``[a, tl_i]``)."""
    return np.int64(mask) | (np.int64(part) << np.int64(n))


@njit(cache=True, inline="always")
def preferred_choice(q, n, se, row, default, c):  # noqa: ANN001
    """Decision of one full state from its action estimates (module doc).

    ``default`` is the management's preferred action (the highest TL known to be
    permitted, else None); ``q[row, a]`` the estimated cost-to-go, ``n[row, a]`` the
    tries (0: no estimate), ``se[row, a]`` the margin (``z`` standard errors) of every
    action of row ``row`` (-1: a state never met). Another action replaces the default
    only if both were tried here and it is better by more than their combined margin.
    """
    if row < 0 or n[row, default] == 0:
        return default
    best = default
    for a in range(c + 1):
        if a == default or n[row, a] == 0 or q[row, a] >= FORBIDDEN_COST:
            continue
        margin = np.sqrt(se[row, a] ** 2 + se[row, default] ** 2)
        if q[row, a] + margin < q[row, default] and q[row, a] < q[row, best]:
            best = a
    return best
