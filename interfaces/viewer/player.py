"""Playing a run on a :class:`~interfaces.viewer.picture.CellPicture` at a chosen speed.

Producers (the run observer, the backend wrapper of ``sbc serve --view``) push items --
observations, segments, gripper commands, panel fields -- and the player's own thread
plays them in order: a segment takes ``duration / speed`` of wall time, drawn at
:data:`FRAME_HZ`, everything else is instant. A simulation runs 50-90 times faster than
real time, so a producer that wants the view to keep up waits with :meth:`Player.wait`
until little is left to play: the run is then paced by the view. Speed 0 plays nothing
in between: each segment jumps to its end (the view follows as fast as the run goes).

The player calls ``draw(picture, panel)`` from its thread after every change, at most
:data:`FRAME_HZ` times a second while a segment plays.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from interfaces.viewer.picture import CellPicture
from sbc.kernel.contracts import CellObservation, TrajectorySegment

#: Frames per second while a segment plays.
FRAME_HZ = 30.0
#: Fastest playback the viewer offers (a multiple of real time).
MAX_SPEED = 100.0
#: Simulated time a belt advance is shown taking [s] (the backends take 0.5 s).
BELT_SLIDE_S = 0.5

Draw = Callable[[CellPicture, dict[str, Any]], None]


@dataclass(frozen=True)
class _Observed:
    obs: CellObservation
    q: tuple[float, ...] | None


@dataclass(frozen=True)
class _Segment:
    segment: TrajectorySegment
    sim_start_s: float


@dataclass(frozen=True)
class _Grip:
    close: bool
    part: int


@dataclass(frozen=True)
class _Panel:
    fields: dict[str, Any]


@dataclass(frozen=True)
class _Reset:
    pass


def check_speed(value: Any, flag: str = "--view-speed") -> float:
    """A playback speed: 0 (no animation) or a multiple of real time up to
    :data:`MAX_SPEED`.

    Raises:
        ConfigError: naming ``flag`` and the value.
    """
    from sbc.kernel.errors import ConfigError

    ok = isinstance(value, int | float) and not isinstance(value, bool)
    if not ok or not np.isfinite(value) or not 0.0 <= float(value) <= MAX_SPEED:
        raise ConfigError(
            f"{flag}: expected 0 (no animation) or a speed up to {MAX_SPEED:g} x real time, "
            f"got {value!r}"
        )
    return float(value)


class Player:
    """Plays pushed items on ``picture`` in a daemon thread (see the module docstring).

    Args:
        picture: What is shown.
        draw: Called with the picture and the panel fields after every change.
        speed: Playback speed (multiple of real time; 0: no animation).
    """

    def __init__(self, picture: CellPicture, draw: Draw, speed: float = 1.0) -> None:
        self.picture = picture
        self.draw = draw
        self.speed = check_speed(speed, "speed")
        self.panel: dict[str, Any] = {}
        self._items: deque[Any] = deque()
        self._cond = threading.Condition()
        self._closed = False
        self._busy = False
        self._left_s = 0.0  # plan time left of the segment playing
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._loop, name="sbc-view-player", daemon=True)
        self._thread.start()

    # -- producers -----------------------------------------------------------------------
    def _push(self, item: Any) -> None:
        with self._cond:
            if self._closed:
                return
            self._items.append(item)
            self._cond.notify_all()

    def reset(self) -> None:
        """A new run: the cell empty, the robot at home."""
        self._push(_Reset())

    def observed(self, obs: CellObservation, q: tuple[float, ...] | None = None) -> None:
        """A measured observation (and joint state)."""
        self._push(_Observed(obs, None if q is None else tuple(q)))

    def segment(self, segment: TrajectorySegment, sim_start_s: float) -> None:
        """A segment that starts at simulated time ``sim_start_s``."""
        self._push(_Segment(segment, float(sim_start_s)))

    def grip(self, close: bool, part: int = 0) -> None:
        """A gripper command."""
        self._push(_Grip(bool(close), int(part)))

    def set_panel(self, **fields: Any) -> None:
        """Panel fields (merged into the shown ones, in play order)."""
        self._push(_Panel(dict(fields)))

    def lag_s(self) -> float:
        """Wall time the items not yet played will take at the current speed."""
        with self._cond:
            return self._lag_locked()

    def _lag_locked(self) -> float:
        if self.speed <= 0:
            return 0.0
        plan = self._left_s + sum(
            float(i.segment.duration_s) for i in self._items if isinstance(i, _Segment)
        )
        return plan / self.speed

    def idle(self) -> bool:
        """Whether everything pushed has been played."""
        with self._cond:
            return not self._items and not self._busy

    def wait(self, lag_s: float = 0.0, timeout_s: float | None = None) -> bool:
        """Block until at most ``lag_s`` of wall time is left to play (0: until all is
        played); returns False if ``timeout_s`` passed first.

        Raises:
            whatever the drawing raised in the player's thread (the run then ends).
        """
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        with self._cond:
            while not self._closed:
                if self.error is not None:
                    raise self.error
                done = not self._items and not self._busy
                if done or (lag_s > 0 and self._lag_locked() <= lag_s):
                    return True
                left = None if deadline is None else deadline - time.monotonic()
                if left is not None and left <= 0:
                    return False
                self._cond.wait(0.05 if left is None else min(0.05, left))
            return True

    def close(self) -> None:
        """Stop playing (what is left is dropped); joins the thread."""
        with self._cond:
            self._closed = True
            self._items.clear()
            self._cond.notify_all()
        if self._thread is not threading.current_thread():
            self._thread.join(timeout=5.0)

    # -- the player's thread -------------------------------------------------------------
    def _loop(self) -> None:
        while True:
            with self._cond:
                while not self._items and not self._closed:
                    self._cond.wait()
                if self._closed:
                    return
                item = self._items.popleft()
                self._busy = True
            try:
                self._play(item)
            except BaseException as exc:  # a drawing error: report it to the producer
                with self._cond:
                    self.error = exc
                    self._busy = False
                    self._cond.notify_all()
                return
            with self._cond:
                self._busy = False
                self._left_s = 0.0
                self._cond.notify_all()

    def _play(self, item: Any) -> None:
        pic = self.picture
        if isinstance(item, _Reset):
            pic.reset()
        elif isinstance(item, _Observed):
            self._slide_belt(item.obs)
            pic.observe(item.obs, item.q)
        elif isinstance(item, _Grip):
            pic.grip(item.close, item.part)
        elif isinstance(item, _Panel):
            self.panel.update(item.fields)
        elif isinstance(item, _Segment):
            self._play_segment(item)
            return
        self.draw(pic, self.panel)

    def _slide_belt(self, obs: CellObservation) -> None:
        """If ``obs`` shows the belt one step on from the picture, show it moving."""
        old = self.picture.belt
        new = tuple(max(0, int(p)) for p in obs.tl_parts)
        if len(new) != len(old) or new[1:] != old[:-1] or not any((*old, new[0])):
            return
        t = 0.0
        last = time.monotonic()
        while t < BELT_SLIDE_S:
            with self._cond:
                if self._closed or self.speed <= 0:
                    return
                speed = self.speed
            self.picture.slide(new[0], t / BELT_SLIDE_S)
            self.draw(self.picture, self.panel)
            time.sleep(1.0 / FRAME_HZ)
            now = time.monotonic()
            t += (now - last) * speed
            last = now

    def _play_segment(self, item: _Segment) -> None:
        seg = item.segment
        duration = float(seg.duration_s)
        t = 0.0  # plan time played
        last = time.monotonic()
        while True:
            with self._cond:
                if self._closed:
                    return
                speed = self.speed
                self._left_s = duration - t
            if speed <= 0:
                t = duration
            q, _, _ = seg.sample(t)
            self.picture.set_joints(np.asarray(q, dtype=float))
            self.panel["sim_time_s"] = item.sim_start_s + t
            self.draw(self.picture, self.panel)
            if t >= duration:
                return
            # Sleep one frame, then advance by the wall time that really passed (the
            # drawing takes time too), so the playback keeps its speed.
            time.sleep(1.0 / FRAME_HZ)
            now = time.monotonic()
            t = min(duration, t + (now - last) * speed)
            last = now
