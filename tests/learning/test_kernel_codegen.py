"""The training loops' compiled code keeps no reference counting inside its loops.

numba counts references to arrays with atomic calls (``NRT_incref``/``NRT_decref``) and
removes the pairs it can prove redundant. A helper inlined into a loop
(``inline="always"``) that uses an array argument on some of its paths only leaves a
pair in every step: the single-agent kernel ran at ~40 % of its speed with two such
pairs. This test compiles the training kernels afresh (a temporary numba cache, in a
subprocess) and reads their LLVM IR: no such call may sit in a block of any loop.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

#: The kernels that run every training step (the bound of benchmarks/bench_kernel.py and
#: the default learners of ``sbc learn``) and the vector environment's step.
KERNELS = (
    "learning.kernel_train.train_single",
    "learning.kernel_train.train_multi",
    "learning.deferral.train_deferral",
    "learning.dyna.train_dyna",
    "learning.vector_kernel.step_all",
)

_LABEL = re.compile(r'^("[^"]+"|[\w.$-]+):')
_TARGET = re.compile(r'label %("[^"]+"|[\w.$-]+)')
_NRT = re.compile(r"call .*@NRT_(incref|decref)\(")


def functions(ir: str) -> dict[str, list[str]]:
    """Body lines of every function defined in an LLVM IR module."""
    out: dict[str, list[str]] = {}
    body: list[str] | None = None
    for line in ir.splitlines():
        if line.startswith("define "):
            name = re.search(r'@("[^"]+"|[\w.$]+)\(', line)
            body = out.setdefault(name.group(1) if name else line, [])
        elif body is not None and line.startswith("}"):
            body = None
        elif body is not None:
            body.append(line)
    return out


def blocks_in_loops(body: list[str]) -> dict[str, list[str]]:
    """The basic blocks of a function that belong to a loop (natural loops of the
    back edges found by a depth-first walk from the entry block)."""
    blocks: dict[str, list[str]] = {"%entry": []}
    order = ["%entry"]
    for line in body:
        m = _LABEL.match(line)
        if m:
            order.append(m.group(1).strip('"'))
            blocks[order[-1]] = []
        else:
            blocks[order[-1]].append(line)
    if not blocks["%entry"]:
        del blocks["%entry"]
        order.remove("%entry")
    succ = {
        b: [t.strip('"') for ln in lines for t in _TARGET.findall(ln)]
        for b, lines in blocks.items()
    }
    pred: dict[str, list[str]] = {b: [] for b in blocks}
    for b, targets in succ.items():
        for t in targets:
            pred[t].append(b)
    state: dict[str, int] = {order[0]: 1}
    stack = [(order[0], iter(succ[order[0]]))]
    back = []
    while stack:
        b, it = stack[-1]
        nxt = next(it, None)
        if nxt is None:
            state[b] = 2
            stack.pop()
        elif state.get(nxt, 0) == 0:
            state[nxt] = 1
            stack.append((nxt, iter(succ[nxt])))
        elif state[nxt] == 1:
            back.append((b, nxt))
    inside: set[str] = set()
    for tail, head in back:
        loop, work = {head, tail}, [tail]
        while work:
            x = work.pop()
            if x != head:
                for p in pred[x]:
                    if p not in loop:
                        loop.add(p)
                        work.append(p)
        inside |= loop
    return {b: blocks[b] for b in inside}


def test_the_loop_finder_sees_a_call_in_a_loop_and_not_outside() -> None:
    ir = textwrap.dedent(
        """\
        define void @f(ptr %a) {
        entry:
          call void @NRT_incref(ptr %a)
          br label %loop
        loop:
          call void @NRT_decref(ptr %a)
          br i1 %c, label %loop, label %done
        done:
          ret void
        }
        """
    )
    inside = blocks_in_loops(functions(ir)["f"])
    assert list(inside) == ["loop"]
    assert sum(bool(_NRT.search(ln)) for ln in inside["loop"]) == 1


_PROBE = """
import json, sys
import numpy as np
from learning.config import LearnerConfig
from learning.trainer import Learner
from learning.vector_env import AssemblyCellVectorEnv
from sbc.kernel.product import default_product

product = default_product()
for kw in (dict(agents="single", preset="paper"), dict(agents="multi", preset="paper"),
           dict(agents="multi"), dict(agents="single")):
    learner = Learner.create(product, 3, LearnerConfig(episodes=200, **kw))
    learner.engine.run(learner, 200)  # the training kernel only: no exact evaluation
envs = AssemblyCellVectorEnv(num_envs=4, tls=3)
envs.reset(seed=0)
envs.step(np.zeros(4, dtype=np.int64))
out = {}
for path in sys.argv[1:]:
    module, name = path.rsplit(".", 1)
    fn = getattr(sys.modules[module], name)
    out[path] = [fn.inspect_llvm(sig) for sig in fn.signatures]
print(json.dumps(out))
"""


@pytest.mark.slow
def test_the_training_loops_keep_no_reference_counting_in_their_loops(tmp_path: Path) -> None:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba")}  # compile afresh
    done = subprocess.run(
        [sys.executable, "-c", _PROBE, *KERNELS], capture_output=True, text=True, env=env,
        cwd=ROOT, check=True,
    )  # fmt: skip
    modules = json.loads(done.stdout)
    assert set(modules) == set(KERNELS)
    found = {}
    for kernel, irs in modules.items():
        assert irs, f"{kernel} was not compiled by the probe"
        # the calls exist under the names looked for (outside the loops: arguments)
        assert any(_NRT.search(ir) for ir in irs), f"{kernel}: no NRT call found at all"
        for ir in irs:
            for name, body in functions(ir).items():
                if name.startswith(("_ZN7cpython", "cfunc.", "NRT_")):
                    continue  # the Python and C wrappers (boxing), and NRT itself
                calls = [
                    ln.strip() for lines in blocks_in_loops(body).values() for ln in lines
                    if _NRT.search(ln)
                ]  # fmt: skip
                if calls:
                    found[kernel] = calls[:4]
    assert not found, f"reference counting inside a loop: {found}"
