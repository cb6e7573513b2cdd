"""The exception hierarchy shared by every layer.

Every error a user can cause derives from :class:`SBCError`; the CLI turns each into one
line and exit code 2. Messages name the file, field or value and say what was expected.
"""

from __future__ import annotations


class SBCError(Exception):
    """Base class of every error the framework raises on purpose."""


class InputError(SBCError):
    """A user-supplied file, argument or value is invalid."""


class ProductError(InputError):
    """A product definition (parts, precedence rules) is invalid."""


class CellError(InputError):
    """A cell definition or layout (transfer locations, poses, robot) is invalid."""


class ConfigError(InputError):
    """A configuration value (episodes, seed, hyper-parameter, CLI flag) is invalid."""


class ControlModelError(InputError):
    """A control-model file is malformed or inconsistent with the product and cell."""


class LineError(InputError):
    """A line file (``line.toml``) or its arrival trace is invalid, or a line run asked
    for something the line cannot do (a forbidden action)."""


class CheckpointError(InputError):
    """A learner checkpoint is malformed or does not match the run it should resume."""


class OutputError(SBCError):
    """An output file cannot be written (refused path, full disk, no permission)."""


class PlanningError(SBCError):
    """The process model could not turn a task into motion."""


class UnreachablePoseError(PlanningError):
    """Inverse kinematics found no solution within the joint limits for a named pose."""


class TrajectoryError(PlanningError):
    """Trajectory generation (ruckig) rejected its input or failed."""


class ForbiddenTaskError(SBCError):
    """A task violates the product rules (empty TL, mounted part, precedence)."""


class InterfaceError(SBCError):
    """A robot interface failed: lost connection, timeout, refused command."""


class ConnectionLostError(InterfaceError):
    """The connection to the robot backend (simulator, controller) was lost."""


class SegmentError(InterfaceError):
    """A trajectory segment does not fit the robot, whatever its state: other joints, too
    long, or outside the position or velocity limits (:func:`sbc.kernel.contracts.check_segment`).

    Attributes:
        field: What does not fit: ``joint_names``, ``times``, ``positions`` or
            ``velocities`` (a controller names the argument it came in).
    """

    def __init__(self, message: str, field: str = "") -> None:
        super().__init__(message)
        self.field = field
