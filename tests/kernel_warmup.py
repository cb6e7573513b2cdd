"""On a first run of the suite, each pytest-xdist worker compiles its share of the
learning kernels before its first test.

numba compiles a kernel on its first call and keeps it in its on-disk cache, which is
empty in a fresh clone: without this, both workers compile the same kernels at the same
time, each for itself (about 30 s of CPU each for the learners' kernels), and the
examples and commands the tests start compile them once more while the cache is still
empty. Here the jobs are shared out between the workers, so each kernel is compiled
once, by one worker, in the first seconds of the run; a worker that needs a kernel of the
other's share before it is cached compiles it itself, as without this. Nothing is
computed for any test: the jobs are tiny runs of the learners whose results are dropped.

Only a run of many tests (:data:`MIN_TESTS`) under two or more workers, with a cold
cache, does it; a run of a few tests compiles only what they use.
"""

from __future__ import annotations

import os
from collections.abc import Callable

#: A run of fewer tests compiles only the kernels it uses.
MIN_TESTS = 200


def _learner(tls: int, timed: bool = False, **config: object) -> None:
    from learning.config import LearnerConfig
    from learning.trainer import Learner
    from sbc.kernel.product import default_product
    from sbc.kernel.timing import uniform_timing

    product = default_product()
    timing = None
    if timed:
        timing = uniform_timing(product.n_parts, tls, 2.5)
        config["objective"] = "time"
    learner = Learner.create(product, tls, LearnerConfig(**config), timing=timing)  # type: ignore[arg-type]
    learner.train()
    learner.evaluate_exact()


def _default_multi() -> None:
    # Two jobs on one worker: they share kernels (the c agents' training, the evaluator).
    _learner(2, agents="multi", steps=2000)
    _learner(2, timed=True, agents="multi", steps=2000)


#: (job, its compile seconds with numba's cache empty, on the development machine): the
#: default learners (one agent; c agents on both objectives) and the paper's.
JOBS: tuple[tuple[Callable[[], None], float], ...] = (
    (lambda: _learner(2, agents="single", steps=2000), 9.0),
    (_default_multi, 7.9),
    (lambda: _learner(2, preset="paper", agents="single", episodes=20), 3.6),
    (lambda: _learner(2, preset="paper", agents="multi", episodes=20), 3.5),
)


def share(worker: int, workers: int) -> list[Callable[[], None]]:
    """The jobs of worker ``worker`` of ``workers``: the longest first, each to the
    worker with the least so far."""
    load = [0.0] * workers
    mine = []
    for job, seconds in sorted(JOBS, key=lambda js: -js[1]):
        k = load.index(min(load))
        load[k] += seconds
        if k == worker:
            mine.append(job)
    return mine


def warm_up(n_tests: int) -> None:
    """Compile this worker's share if the run is large, parallel and its cache cold."""
    name = os.environ.get("PYTEST_XDIST_WORKER", "")
    workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    if not name.startswith("gw") or workers < 2 or n_tests < MIN_TESTS:
        return
    from learning import deferral, dyna, exact, kernel_train

    kernels = (dyna.train_dyna, deferral.train_deferral, kernel_train.train_multi, exact._iterate)
    from learning.kernel import cache_is_cold

    if not cache_is_cold(*kernels):
        return
    for job in share(int(name[2:]), workers):
        job()
