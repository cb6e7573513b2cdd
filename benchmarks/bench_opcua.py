"""Per-cycle overhead of the OPC UA round trips against the direct backend.

Starts ``sbc serve --interface BACKEND`` as a separate process on a free loopback port
(a controller has its own CPU and interpreter, so client and server do not share a
GIL), then runs the same greedy strategy for the same seeds directly on BACKEND and
through ``--interface opcua``, and prints the runtime loop's wall time per belt cycle
for both, their difference (the overhead), the requests per cycle and the time per
request. ``connect`` (session, Reset) is outside the loop and reported separately.
Usage::

    python benchmarks/bench_opcua.py [--seeds 10] [--backend kinematic|pybullet]
        [--security none|sign-encrypt] [--rate-hz 100]
"""

from __future__ import annotations

import argparse
import os
import re
import secrets
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from control_models.baseline import GreedyStrategy as Greedy
from interfaces import create_interface
from process_models import ProcessModel
from sbc.kernel.product import default_product
from sbc.kernel.runtime import run


def start_server(backend: str, password: str, cert_dir: str) -> tuple[subprocess.Popen, str]:
    """``sbc serve`` in a subprocess; returns it and its endpoint once it listens."""
    env = dict(os.environ, SBC_OPCUA_PASSWORD=password, PYTHONUNBUFFERED="1")
    cmd = [sys.executable, "-m", "sbc.cli", "serve", "--interface", backend]
    cmd += ["--endpoint", "opc.tcp://127.0.0.1:0", "--cert-dir", cert_dir]
    proc = subprocess.Popen(
        cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env
    )
    assert proc.stderr is not None
    for line in proc.stderr:
        found = re.search(r"listening on (opc\.tcp://\S+)", line)
        if found:
            return proc, found.group(1)
    raise SystemExit(f"sbc serve did not start (exit code {proc.wait()})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--backend", default="kinematic", choices=["kinematic", "pybullet"])
    ap.add_argument("--security", default="none", choices=["none", "sign-encrypt"])
    ap.add_argument("--rate-hz", type=float, default=100.0)
    args = ap.parse_args()
    product = default_product()
    pm = ProcessModel.create(product, 3, robot="panda")
    cm = Greedy(product, 3)
    password = secrets.token_urlsafe(16)
    # The server keeps its certificate here, so the client can trust it (sign-encrypt).
    pki = tempfile.mkdtemp(prefix="sbc-bench-opcua-")
    proc, endpoint = start_server(args.backend, password, pki)
    try:
        direct_wall = remote_wall = connect_wall = 0.0
        cycles = requests = 0
        for seed in range(args.seeds):
            direct = create_interface(
                args.backend,
                product=product,
                cell=pm.cell_spec(),
                robot=pm.robot_spec(),
                motion=pm.motion_model(),
            )
            with direct:
                res_d = run(cm, pm, direct, seed=seed)
            remote = create_interface(
                "opcua",
                product=product,
                cell=pm.cell_spec(),
                robot=pm.robot_spec(),
                motion=pm.motion_model(),
                endpoint=endpoint,
                password=password,
                security=args.security,
                server_cert=str(Path(pki) / "server-cert.der"),
                rate_hz=args.rate_hz,
            )
            t0 = time.perf_counter()
            remote.connect()
            connect_wall += time.perf_counter() - t0
            try:
                before = remote.round_trips
                res_r = run(cm, pm, remote, seed=seed)
                requests += remote.round_trips - before
            finally:
                remote.close()
            same = [r.key() for r in res_d.log] == [r.key() for r in res_r.log]
            direct_wall += res_d.wall_seconds
            remote_wall += res_r.wall_seconds
            cycles += res_r.cycles
            print(
                f"seed {seed}: cycles {res_r.cycles}, direct "
                f"{1000 * res_d.wall_seconds / res_d.cycles:.2f} ms/cycle, opcua "
                f"{1000 * res_r.wall_seconds / res_r.cycles:.2f} ms/cycle, same task log {same}",
                flush=True,
            )
    finally:
        proc.terminate()
        proc.wait(30)
        shutil.rmtree(pki, ignore_errors=True)
    d = 1000 * direct_wall / cycles
    r = 1000 * remote_wall / cycles
    print(f"backend: {args.backend}")
    print(f"security: {args.security}")
    print(f"cycles: {cycles}")
    print(f"direct_ms_per_cycle: {d:.2f}")
    print(f"opcua_ms_per_cycle: {r:.2f}")
    print(f"overhead_ms_per_cycle: {r - d:.2f}")
    print(f"requests_per_cycle: {requests / cycles:.2f}")
    print(f"ms_per_request: {(r - d) * cycles / max(requests, 1):.3f}")
    print(f"connect_ms: {1000 * connect_wall / args.seeds:.1f}")


if __name__ == "__main__":
    main()
