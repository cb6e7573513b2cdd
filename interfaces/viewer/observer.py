"""Feeding the viewer: from a run (:class:`ViewObserver`) or from a served backend
(:class:`ViewedInterface`).

``sbc run --view`` adds a :class:`ViewObserver` to the runtime's observers. It is told
the measured cell at the start of every cycle and each plan before it is sent; it plays
the plan while the backend executes it, and the next plan waits until the view has
shown this one, so the run goes at the view's speed (a backend that runs faster than
real time, as PyBullet does, is slowed down to it; one that is slower, a real
controller, is not sped up). The view shows the *plan* in between observations: a
backend's own measurements reach it at the start of each cycle.

``sbc serve --view`` wraps the served backend in a :class:`ViewedInterface`, which shows
every segment, gripper command and belt advance the OPC UA clients command, after the
backend has carried it out. It never holds a call for more than
:data:`MAX_SERVE_WAIT_S`, so a client's call timeouts hold whatever the speed.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from typing import Any

from interfaces.plans import describe_action, describe_task, timeline
from interfaces.viewer.picture import CellPicture
from interfaces.viewer.player import Player
from interfaces.viewer.scene import CellScene
from sbc.kernel.contracts import (
    CellObservation,
    GripperCommand,
    Interface,
    JointState,
    MotionPlan,
    RunObserver,
    State,
    TrajectorySegment,
)
from sbc.kernel.errors import SBCError

#: Longest a served backend's call waits for the view [s] (the OPC UA client's call
#: timeout is 5 s plus twice a trajectory's duration).
MAX_SERVE_WAIT_S = 2.0


def _player(scene: CellScene, picture: CellPicture, speed: float) -> Player:
    player = Player(picture, scene.draw, speed)

    def on_speed(value: float) -> None:
        player.speed = value  # the slider in the browser

    scene.add_speed_control(speed, on_speed)
    return player


class ViewObserver(RunObserver):
    """Shows a run in a :class:`CellScene` (see the module docstring).

    Args:
        scene: The viser scene.
        n_parts: Parts n of the product.
        speed: Playback speed, a multiple of real time (0: no animation, the run is not
            paced).
        title: First line of the panel.
    """

    def __init__(self, scene: CellScene, n_parts: int, speed: float = 1.0, title: str = "") -> None:
        self.scene = scene
        self.n_parts = n_parts
        self.picture = CellPicture(scene.cell, scene.robot, n_parts, scene.motion)
        self.player = _player(scene, self.picture, speed)
        self.title = title

    def run_started(self, interface: Interface, seed: int) -> None:
        self.player.reset()
        fields: dict[str, Any] = {"status": f"running ({interface.name}, seed {seed})"}
        if self.title:
            fields["title"] = self.title
        self.player.set_panel(**fields)

    def cell_observed(
        self, cycle: int, obs: CellObservation, state: State, joints: JointState, sim_time_s: float
    ) -> None:
        self.player.observed(obs, joints.positions_rad)
        self.player.set_panel(cycle=cycle, state=tuple(state), sim_time_s=sim_time_s)

    def plan_started(
        self, cycle: int, state: State, action: int, plan: MotionPlan, sim_time_s: float
    ) -> None:
        p = self.player
        p.set_panel(action=describe_action(action, tuple(state), self.n_parts))
        steps = timeline(plan)
        current = -2
        if not steps and plan.tasks:
            p.set_panel(task=describe_task(plan.tasks[0]))
        for ts in steps:
            if ts.task_index != current and ts.task_index >= 0:
                current = ts.task_index
                p.set_panel(task=describe_task(plan.tasks[current]))
            if isinstance(ts.step, GripperCommand):
                p.grip(ts.step.close, ts.step.part)
            else:
                p.segment(ts.step, sim_time_s + ts.start_s)
        # Let the backend start on this plan while the view still shows the previous
        # one, at most: the run goes at the view's speed.
        if p.speed > 0:
            p.wait(lag_s=plan.duration_s / p.speed)

    def run_ended(self, assembled: bool, cycles: int, sim_time_s: float) -> None:
        status = "assembled" if assembled else "not assembled"
        self.player.set_panel(status=f"{status} after {cycles} cycles", sim_time_s=sim_time_s)
        self.player.wait(0.0)

    def close(self) -> None:
        """Stop the player's thread."""
        self.player.close()


class ViewedInterface(Interface):
    """A backend that shows what it does in a :class:`CellScene` (``sbc serve --view``).

    Every call goes to ``inner``; after it succeeded, the view is told. Capabilities of
    ``inner`` (rendering, part poses, collisions) are not forwarded: the OPC UA server
    uses none of them.

    Args:
        inner: The backend (not yet connected).
        scene: The viser scene.
        n_parts: Parts n of the product.
        speed: Playback speed (0: no animation).
        state_of: Maps an observation to the state vector shown in the panel (the
            process model's ``state_vector``), or None.
    """

    def __init__(
        self,
        inner: Interface,
        scene: CellScene,
        n_parts: int,
        speed: float = 1.0,
        state_of: Callable[[CellObservation], State] | None = None,
    ) -> None:
        self.inner = inner
        self.name = inner.name
        self.scene = scene
        self.picture = CellPicture(scene.cell, scene.robot, n_parts, scene.motion)
        self.player = _player(scene, self.picture, speed)
        self.state_of = state_of
        self.cycle = 0

    def _observed(self) -> None:
        obs = self.inner.observe()
        self.player.observed(obs, self.inner.read_joint_state().positions_rad)
        fields: dict[str, Any] = {"cycle": self.cycle, "sim_time_s": self.inner.sim_time_s}
        if self.state_of is not None:
            # A cell the state vector cannot describe: show the rest.
            with contextlib.suppress(SBCError):
                fields["state"] = tuple(self.state_of(obs))
        self.player.set_panel(**fields)

    def connect(self) -> None:
        self.inner.connect()

    def reset(self, seed: int) -> None:
        self.inner.reset(seed)
        self.cycle = 1
        self.player.reset()
        self.player.set_panel(status=f"served ({self.inner.name}, seed {seed})", task="-")
        self._observed()

    def close(self) -> None:
        try:
            self.inner.close()
        finally:
            self.player.close()

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.inner.joint_names

    def read_joint_state(self) -> JointState:
        return self.inner.read_joint_state()

    def execute_segment(self, segment: TrajectorySegment) -> None:
        start = self.inner.sim_time_s
        self.inner.execute_segment(segment)
        self.player.segment(segment, start)
        if self.player.speed > 0:
            self.player.wait(
                lag_s=float(segment.duration_s) / self.player.speed, timeout_s=MAX_SERVE_WAIT_S
            )

    def close_gripper(self, part: int) -> None:
        self.inner.close_gripper(part)
        self.player.grip(True, part)
        self.player.set_panel(task=f"gripper closed on part {part}" if part else "gripper closed")

    def open_gripper(self) -> None:
        self.inner.open_gripper()
        self.player.grip(False)
        self.player.set_panel(task="gripper opened")

    def observe(self) -> CellObservation:
        return self.inner.observe()

    def advance_belt(self) -> None:
        self.inner.advance_belt()
        self.cycle += 1
        self._observed()

    @property
    def sim_time_s(self) -> float:
        return self.inner.sim_time_s
