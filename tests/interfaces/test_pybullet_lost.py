"""The PyBullet physics server lost mid-run: the runtime stops cleanly, naming the cycle."""

from __future__ import annotations

import pybullet as pb
import pytest

from control_models.baseline import GreedyStrategy as Greedy
from interfaces import create_interface
from process_models import ProcessModel
from sbc.kernel.errors import ConnectionLostError
from sbc.kernel.runtime import run


def test_server_lost_mid_run(product):
    pm = ProcessModel.create(product, 3, robot="panda")
    iface = create_interface(
        "pybullet",
        product=pm.product,
        cell=pm.cell_spec(),
        robot=pm.robot_spec(),
        motion=pm.motion_model(),
    )

    def kill_at_cycle_4(cycle, state, action):
        if cycle == 4:
            pb.disconnect(physicsClientId=iface._cid)  # the server dies under the runtime

    with iface, pytest.raises(ConnectionLostError, match=r"^cycle 4: .*physics server is gone"):
        run(Greedy(product, 3), pm, iface, seed=2, on_cycle=kill_at_cycle_4)


def test_failed_connect_releases_the_client(product, monkeypatch):
    """A cell that cannot be built leaves no physics client behind."""
    from interfaces._quiet_pybullet import pb as bullet
    from interfaces.pybullet_backend import PyBulletInterface

    pm = ProcessModel.create(product, 3, robot="panda")
    iface = create_interface(
        "pybullet",
        product=pm.product,
        cell=pm.cell_spec(),
        robot=pm.robot_spec(),
        motion=pm.motion_model(),
    )

    seen = []

    def broken_build(self, seed):
        seen.append(self._cid)
        raise RuntimeError("station missing")

    monkeypatch.setattr(PyBulletInterface, "_build", broken_build)
    with pytest.raises(RuntimeError, match="station missing"), iface:
        iface.reset(2)
    assert iface._cid is None
    assert seen and not bullet.isConnected(physicsClientId=seen[0])
