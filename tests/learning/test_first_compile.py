"""A first run's kernels compiled on two cores: all of them land in the cache, the run's
results do not change."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[2]


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="fork is used on Linux only")
def test_every_kernel_is_cached_and_the_run_is_unchanged(tmp_path: Path) -> None:
    # The default learner (c agents); which kernels each learner calls: test_cli_ux.
    code = textwrap.dedent(
        f"""
        import sys
        sys.path.insert(0, {str(ROOT)!r})
        import numpy as np
        from learning import kernel as K
        from learning.config import LearnerConfig
        from learning.engines import compiled_kernels
        from learning.first_compile import compile_on_two_cores
        from learning.trainer import Learner
        from sbc.kernel.product import default_product

        def learner():
            config = LearnerConfig(agents="multi", steps=20_000, curve_points=2)
            return Learner.create(default_product(), 2, config)

        first = learner()
        kernels = compiled_kernels(first)
        assert K.cache_is_cold(*kernels)
        assert compile_on_two_cores(first)
        assert first.done == 0 and not first.curve  # the learner is as it was
        assert not K.cache_is_cold(*kernels), "a kernel is not in the cache"
        first.train()
        plain = learner()
        plain.train()
        assert np.array_equal(first.dense_actions(), plain.dense_actions())
        assert first.evaluate_exact() == plain.evaluate_exact()
        print("ok")
        """
    )
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba")}
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=600, env=env
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip() == "ok"


def test_a_library_call_never_forks(monkeypatch: pytest.MonkeyPatch, module) -> None:
    from learning import first_compile
    from learning import kernel as K
    from learning.config import LearnerConfig
    from learning.trainer import Learner

    def no_fork() -> int:
        raise AssertionError("a user's process was forked")

    monkeypatch.setattr(os, "fork", no_fork)
    monkeypatch.setattr(K, "cache_is_cold", lambda *kernels: True)  # as on a first run
    learner = Learner.create(module, 2, LearnerConfig(agents="multi", steps=1000))
    assert first_compile._allowed is False  # only the sbc program allows it
    assert first_compile.compile_if_cold(learner) is False


def test_an_index_of_an_older_source_counts_as_cold(monkeypatch: pytest.MonkeyPatch) -> None:
    from learning import kernel as K
    from learning.config import LearnerConfig
    from learning.trainer import Learner
    from sbc.kernel.product import default_product

    Learner.create(default_product(), 1, LearnerConfig(preset="paper", episodes=10)).train()
    cache_file = K.train_single._cache._cache_file
    assert not K.cache_is_cold(K.train_single)  # just compiled or loaded: in the cache
    # numba stamps its index with the source file's mtime and size; an edit or an
    # upgrade changes them, and numba then recompiles although the index exists
    monkeypatch.setattr(cache_file, "_source_stamp", (0.0, 0))
    assert K.cache_is_cold(K.train_single)
