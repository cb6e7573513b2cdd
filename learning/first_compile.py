"""A first run compiles its kernels on two cores instead of one after the other.

On a first run (numba's cache empty) a learning command compiles its training kernel,
then its strategy kernel, then its exact evaluator, each on first use, one core busy
and the others idle. :func:`compile_on_two_cores` overlaps them: a forked child compiles
the training kernel (a throw-away step of a copy of the run: nothing it does reaches the
parent) while this process compiles the strategy and the evaluator (on the untrained
tables, with the run's own argument types); both land in numba's on-disk cache, which
the run then loads. Nothing is computed twice except the child's one step, and the run's
draws and results are those of a run without it (tested).

Only where ``fork`` is the platform's way (Linux), and only in the ``sbc`` program's own
process (:func:`allow_fork`): elsewhere it does nothing and the kernels compile on first
use as before.
"""

from __future__ import annotations

import os
import sys
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from learning.trainer import Learner

#: Cycles of the throw-away evaluation: enough to compile the evaluator's loop.
_CYCLES = 2
#: Whether this process may fork (only the ``sbc`` program's own process says so).
_allowed = False


def allow_fork() -> None:
    """Let :func:`compile_if_cold` fork this process: called by the ``sbc`` program,
    whose process is its own; a library call from a user's process never forks it."""
    global _allowed
    _allowed = True


def compile_if_cold(learner: Learner) -> bool:
    """:func:`compile_on_two_cores` where it is allowed (:func:`allow_fork`) and one of
    ``learner``'s kernels is not in numba's cache; returns whether it forked."""
    if not _allowed:
        return False
    from learning import kernel as K
    from learning.engines import compiled_kernels

    return K.cache_is_cold(*compiled_kernels(learner)) and compile_on_two_cores(learner)


def compile_on_two_cores(learner: Learner) -> bool:
    """Compile ``learner``'s kernels (:func:`learning.engines.compiled_kernels`) into
    numba's cache, the training kernel in a forked child, the others here; returns
    whether it forked (False where fork is not used). ``learner`` is not changed."""
    if not sys.platform.startswith("linux"):
        return False
    sys.stdout.flush()
    sys.stderr.flush()  # a child's buffers are never written: nothing said twice
    pid = os.fork()
    if pid == 0:  # the child: one step of the run, thrown away with the process
        code = 1
        try:
            learner.engine.run(learner, learner.done + 1)
            code = 0
        finally:
            os._exit(code)
    from learning.exact import evaluate_actions
    from learning.time_exact import evaluate_timed
    from sbc.kernel.mdp import state_space

    try:
        space = state_space(learner.product, learner.tls)
        actions = learner.dense_actions()
        if learner.timing is None:
            evaluate_actions(space, actions, _CYCLES, detail=False)
        else:
            evaluate_timed(space, actions, learner.timing, _CYCLES, False)
    finally:
        os.waitpid(pid, 0)  # the training kernel is in the cache (or compiles on use)
    return True
