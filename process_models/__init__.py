"""The process model (PM): robot kinematics, cell layout, IK, task transformers.

Public entry points: :class:`ProcessModel` (the facade), :func:`load_robot`,
:func:`load_layout`.
"""

from __future__ import annotations

from process_models.layout import CellLayout, load_layout
from process_models.model import ProcessModel
from process_models.robot import RobotModel, load_robot
from process_models.state import UNKNOWN_PART
from process_models.trajectory import RuckigSegment

__all__ = [
    "UNKNOWN_PART",
    "CellLayout",
    "ProcessModel",
    "RobotModel",
    "RuckigSegment",
    "load_layout",
    "load_robot",
]
