"""The compiled hot loops: environment step, Q-learning (one agent and c agents with the
management component), greedy evaluation. Everything here is numba ``njit(cache=True)``.

States are integer keys: ``mask | tl_1 << n | tl_2 << (n + b) | ...`` with ``mask`` the
bit mask of mounted parts and ``b`` bits per transfer location. The data structure DS of
the paper is an open-addressing hash table ``keys -> row`` per Q-matrix; Q-matrices get a
new row for every newly explored state, so memory grows with what is explored. Tables
are preallocated by the caller and grown between episode batches (see
:mod:`learning.qtable`); a kernel returns early when a table might overflow.

Random numbers come from a SplitMix64 generator whose whole state is one ``uint64`` in
an array, so a run is reproducible from its seed and can be checkpointed exactly.

The kernel lives in three modules, all re-exported here (import from this one):
:mod:`learning.kernel_core` (random numbers, state keys, DS, the environment step),
:mod:`learning.kernel_train` (:class:`Run`, :func:`train_single`, :func:`train_multi`)
and :mod:`learning.kernel_eval` (:class:`Policy`, :func:`policy_action`,
:func:`evaluate`). Numba's cache checks only the file of the function it compiled: after
editing ``kernel_core.py``, the kernels that inline from it are rebuilt only once their
own files change (or ``__pycache__`` is cleared).
"""

from __future__ import annotations

from typing import Any

from learning.kernel_core import (
    ARB_INDEX,
    ARB_VALUE,
    MODE_MULTI,
    MODE_SINGLE,
    MODE_TABLE,
    N_STATS,
    NONE_ALL,
    NONE_LAST,
    NONE_NOBODY,
    NONE_RANDOM,
    ROW_DTYPE,
    ST_CYCLES,
    ST_CYCLES_SQ,
    ST_EPISODES,
    ST_FORBIDDEN,
    ST_MISSING,
    ST_STEPS,
    ST_SUCCESS,
    ST_TRUNCATED,
    _epsilon,
    _greedy,
    _max_q,
    _slot,
    belt_digits,
    encode,
    encode_agent,
    env_step,
    find_row,
    get_row,
    packed_step,
    permitted,
    rand_float,
    rand_int,
    rand_u64,
    shift_belt,
)
from learning.kernel_eval import Policy, agent_proposal, det_greedy, evaluate, policy_action
from learning.kernel_train import (
    Run,
    _learn,
    _more_parts,
    make_run,
    train_multi,
    train_single,
    untimed_tables,
)

__all__ = [
    "ARB_INDEX",
    "ARB_VALUE",
    "MODE_MULTI",
    "MODE_SINGLE",
    "MODE_TABLE",
    "NONE_ALL",
    "NONE_LAST",
    "NONE_NOBODY",
    "NONE_RANDOM",
    "ROW_DTYPE",
    "N_STATS",
    "ST_CYCLES",
    "ST_CYCLES_SQ",
    "ST_EPISODES",
    "ST_FORBIDDEN",
    "ST_MISSING",
    "ST_STEPS",
    "ST_SUCCESS",
    "ST_TRUNCATED",
    "Policy",
    "Run",
    "_epsilon",
    "_greedy",
    "_learn",
    "_max_q",
    "_more_parts",
    "_slot",
    "agent_proposal",
    "cache_is_cold",
    "det_greedy",
    "encode",
    "encode_agent",
    "env_step",
    "evaluate",
    "belt_digits",
    "find_row",
    "get_row",
    "make_run",
    "packed_step",
    "permitted",
    "policy_action",
    "rand_float",
    "rand_int",
    "rand_u64",
    "shift_belt",
    "train_multi",
    "train_single",
    "untimed_tables",
]


def cache_is_cold(*kernels: Any) -> bool:
    """Whether any of ``kernels`` (default: the training kernels) is not in numba's
    on-disk cache yet (the first run after installing compiles it, which takes seconds)."""
    import os

    for fn in kernels or (train_single, train_multi):
        try:
            cache_file = fn._cache._cache_file
            if not os.path.exists(cache_file._index_path):
                return True
            # An index written for an older source of the function is stale: numba
            # recompiles (after an upgrade, or an edit of an editable install).
            if not cache_file._load_index():
                return True
        except (OSError, EOFError, ValueError):  # an unreadable index: numba recompiles
            return True
        except AttributeError:  # another numba layout: assume compiled, say nothing
            return False
    return False
