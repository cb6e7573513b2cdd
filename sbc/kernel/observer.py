"""The observer of a run: :class:`RunObserver` (viewers, recorders, progress bars).
``from sbc.kernel.contracts import RunObserver`` works as well.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from sbc.kernel.specs import CellObservation, JointState, MotionPlan, State

if TYPE_CHECKING:
    from sbc.kernel.contracts import Interface


class RunObserver:
    """Watches a run without taking part: viewers, recorders, progress bars.

    :func:`sbc.kernel.runtime.run` calls, in this order: :meth:`run_started` once, then per
    belt cycle :meth:`cell_observed` (the measured cell at the start of the cycle) and,
    unless the run stops there, :meth:`plan_started` just before the plan is sent; then
    :meth:`run_ended`. Every method is a no-op unless overridden. An observer must not
    command the interface (it may read it: render, measure); an exception it raises
    ends the run like any other failure.
    """

    def run_started(self, interface: Interface, seed: int) -> None:
        """The cell has been reset with ``seed``."""

    def cell_observed(
        self, cycle: int, obs: CellObservation, state: State, joints: JointState, sim_time_s: float
    ) -> None:
        """Cycle ``cycle`` (1-based) starts with this measured cell."""

    def plan_started(
        self, cycle: int, state: State, action: int, plan: MotionPlan, sim_time_s: float
    ) -> None:
        """``plan`` (for ``action``; -1 is the final stop) is about to be executed."""

    def run_ended(self, assembled: bool, cycles: int, sim_time_s: float) -> None:
        """The run is over (the module assembled, or the cycles ran out)."""
