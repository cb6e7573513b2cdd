"""Line models: a discrete-event model of the assembly line around the cell (SimPy).

Upstream sections deliver parts (:mod:`line_models.config`: the paper's uniform part
per cycle, a weighted mix, Poisson arrivals in time, a replayed CSV trace) through an
upstream buffer of finite capacity (:mod:`line_models.buffer`) onto the belt; the robot
runs a strategy with task durations from a :class:`sbc.kernel.timing.RobotClock`; unused parts
and finished modules leave (:mod:`line_models.sim`). :mod:`line_models.report` gives
the figures, :mod:`line_models.plots` the pictures.

The layer sits beside the control, process and interface models: it imports only the
kernel (``sbc``) and SimPy; durations come in as a :class:`sbc.kernel.timing.CellTiming` or a
clock the caller built from the process model.
"""

from line_models.config import LineConfig, LineError, load_line
from line_models.report import LineReport, report
from line_models.sim import Line, LineStep, TaskRecord

__all__ = [
    "Line",
    "LineConfig",
    "LineError",
    "LineReport",
    "LineStep",
    "TaskRecord",
    "load_line",
    "report",
]
