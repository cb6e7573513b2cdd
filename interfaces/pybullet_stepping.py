"""Stepping the PyBullet backend's simulation: the motor commands, one fixed physics step
(contacts counted, clearance measured on every move, step listeners called, the GUI paced to real
time), and holding still, which lets the time of a cell at rest pass without physics
steps. A layer of :class:`~interfaces.pybullet_backend.PyBulletInterface`.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from interfaces._quiet_pybullet import pb
from interfaces.pybullet_contacts import _Contacts

#: While the robot holds still (a None cycle, a gripper command's end), the cell is at
#: rest once every joint moves slower than this [rad/s] and every part's centre slower
#: than ``_REST_SPEED_M_S`` [m/s] and its turn than ``_REST_PART_RAD_S`` (a freshly
#: spawned part rocks at a few mrad/s for a second: < 0.5 mm/s at its edge) ...
_REST_JOINT_RAD_S = 1e-3
_REST_SPEED_M_S = 1e-3
_REST_PART_RAD_S = 2e-2
#: ... checked every this many steps of a hold; the rest of the hold then advances the
#: clock without stepping (nothing would move: a step of a cell at rest returns it).
_REST_CHECK_STEPS = 6


class _Stepping(_Contacts):
    """The simulation clock and the motors."""

    def _command(self) -> None:
        c = self._cid
        pb.setJointMotorControlArray(
            self._robot,
            self._arm,
            pb.POSITION_CONTROL,
            targetPositions=self._target.tolist(),
            targetVelocities=self._target_vel,
            forces=self._forces,
            positionGains=[self.position_gain] * len(self._arm),
            velocityGains=[1.0] * len(self._arm),
            physicsClientId=c,
        )
        for j, q, f, v in zip(
            self._fingers,
            self._finger_target,
            self._finger_forces,
            self._finger_speeds,
            strict=True,
        ):
            # Full gain at the URDF's speed limit: the fingers reach the part within one
            # gripper command (the default gain of 0.1 left them 2 mm short after 0.2 s).
            pb.setJointMotorControl2(
                self._robot,
                j,
                pb.POSITION_CONTROL,
                targetPosition=q,
                force=f,
                positionGain=1.0,
                velocityGain=1.0,
                maxVelocity=v,
                physicsClientId=c,
            )

    def _step(self) -> None:
        self._belt_before_step()
        pb.stepSimulation(physicsClientId=self._cid)
        self._steps += 1
        self._physics_steps += 1
        self._belt_after_step()
        self._count_contacts()
        if self._phase != "hold":
            self._measure_clearance()
        t = self._steps * self.dt
        for fn in tuple(self._listeners):
            fn(t)
        if self.gui:
            # Pace the GUI to real time; DIRECT mode never sleeps.
            lag = t - (time.perf_counter() - self._wall0)
            if lag > 0:
                time.sleep(lag)

    def _hold(self, duration_s: float) -> None:
        """Step for ``duration_s`` holding the current targets (one move of the contact
        accounting: the rules of the move before it still hold)."""
        self._target_vel = [0.0] * len(self._arm)
        self._command()
        self._ledger.begin_move("hold")
        n = max(0, int(round(duration_s / self.dt)))
        try:
            for i in range(1, n + 1):
                self._step()
                if self.skip_rest and i % _REST_CHECK_STEPS == 0 and i < n and self._at_rest():
                    self._pass_time(n - i)
                    return
        finally:
            self._end_move()

    def _at_rest(self) -> bool:
        """Whether every joint of the robot and every part is (nearly) still."""
        c = self._cid
        joints = [*self._arm, *self._fingers]
        for state in pb.getJointStates(self._robot, joints, physicsClientId=c):
            if abs(state[1]) > _REST_JOINT_RAD_S:
                return False
        for body in self._parts:
            lin, ang = pb.getBaseVelocity(body, physicsClientId=c)
            if max(map(abs, lin)) > _REST_SPEED_M_S or max(map(abs, ang)) > _REST_PART_RAD_S:
                return False
        return True

    def _pass_time(self, steps: int) -> None:
        """Advance the clock by ``steps`` physics steps of a cell at rest."""
        for _ in range(steps):
            self._steps += 1
            t = self._steps * self.dt
            for fn in tuple(self._listeners):
                fn(t)

    def add_step_listener(self, fn: Callable[[float], None]) -> None:
        """Call ``fn(sim_time_s)`` after every simulation step (recordings)."""
        self._listeners.append(fn)

    def remove_step_listener(self, fn: Callable[[float], None]) -> None:
        """Undo :meth:`add_step_listener`."""
        if fn in self._listeners:
            self._listeners.remove(fn)
