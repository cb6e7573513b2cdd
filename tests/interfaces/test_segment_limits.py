"""Every backend refuses a segment outside its robot's limits (one kernel check), and
the PyBullet backend reports a target it did not reach as an error, never success."""

from __future__ import annotations

import numpy as np
import pytest

from interfaces.conformance import smooth_segment
from sbc.kernel.errors import InterfaceError, SegmentError
from tests.interfaces.conftest import running


@pytest.mark.parametrize("backend", ["kinematic", "pybullet"])
def test_segments_beyond_the_robots_limits_are_refused(backend, pm):
    with running(backend, pm, 0) as iface:
        q = np.asarray(iface.read_joint_state().positions_rad)
        for joint, target in [(3, 1e300), (3, 100.0), (0, -3.5)]:
            goal = q.copy()
            goal[joint] = target
            seg = smooth_segment(iface.joint_names, q, goal, duration_s=1.0)
            name = iface.joint_names[joint]
            with pytest.raises(SegmentError, match=f"{name} .*outside its limits"):
                iface.execute_segment(seg)
        too_fast = smooth_segment(iface.joint_names, q, q + 0.5, duration_s=0.05)
        with pytest.raises(SegmentError, match="beyond its limit"):
            iface.execute_segment(too_fast)
        # Refused before anything moved.
        np.testing.assert_array_equal(iface.read_joint_state().positions_rad, q)


def test_pybullet_reports_a_target_it_did_not_reach(pm):
    # Motors too weak to hold the arm against gravity: the joints sag off the target.
    with running("pybullet", pm, 0, force_scale=1e-3) as iface:
        q = np.asarray(iface.read_joint_state().positions_rad)
        seg = smooth_segment(iface.joint_names, q, q + 0.05, duration_s=0.5)
        with pytest.raises(InterfaceError, match=r"segment end not reached: joint \w+ is at"):
            iface.execute_segment(seg)
