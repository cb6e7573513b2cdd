"""The upstream buffer between the upstream section and TL 1, with its statistics."""

from __future__ import annotations

from collections import deque

import simpy


class UpstreamBuffer:
    """A FIFO of parts of finite capacity that blocks the upstream section when full.

    The upstream section :meth:`put` s a part and waits on the returned event: at once if
    there is room, else it holds the part (blocked) until the belt :meth:`take` s one. With
    capacity 0 there is no storage: a part waits in the upstream section until the belt
    takes it directly.

    Args:
        env: The simulation environment.
        capacity: Parts the buffer holds (>= 0).
        record: Keep the level over time (for plots).
    """

    def __init__(self, env: simpy.Environment, capacity: int, record: bool = False) -> None:
        self.env = env
        self.capacity = int(capacity)
        self.items: deque[int] = deque()
        self._held: tuple[int, simpy.Event] | None = None
        self._blocked_since = 0.0
        self._last_change = 0.0
        self._area = 0.0  # integral of the level over time
        self._level_before = 0
        self.max_level = 0
        self.blocked_s = 0.0
        self.arrived = 0
        self.takes = 0
        self.empty_takes = 0
        self.history: list[tuple[float, int]] | None = [(0.0, 0)] if record else None

    @property
    def level(self) -> int:
        """Parts in the buffer (a part held by a blocked upstream not counted)."""
        return len(self.items)

    def has_room(self) -> bool:
        """Whether a part delivered now goes in at once."""
        return self._held is None and len(self.items) < self.capacity

    @property
    def blocked(self) -> bool:
        """The upstream section holds a part it cannot deliver."""
        return self._held is not None

    def _changed(self) -> None:
        now = self.env.now
        self._area += (now - self._last_change) * self._level_before
        self._last_change = now
        self.max_level = max(self.max_level, len(self.items))
        if self.history is not None:
            self.history.append((now, len(self.items)))

    def _mark(self) -> None:
        self._level_before = len(self.items)

    def fill(self, parts: list[int]) -> None:
        """Parts in the buffer at the start (they count as arrived)."""
        self.items.extend(parts)
        self.arrived += len(parts)
        self.max_level = max(self.max_level, len(self.items))
        if self.history is not None:
            self.history[-1] = (0.0, len(self.items))

    def put(self, part: int) -> simpy.Event:
        """Deliver ``part``; the event succeeds once it is in (or, capacity 0, taken)."""
        ev = self.env.event()
        if self._held is not None:
            raise RuntimeError("one upstream section: it cannot put while blocked")
        if len(self.items) < self.capacity:
            self._mark()
            self.items.append(part)
            self.arrived += 1
            self._changed()
            ev.succeed()
        else:
            self._held = (part, ev)
            self._blocked_since = self.env.now
        return ev

    def pass_on(self, part: int) -> int:
        """A belt advance fed per cycle: ``part`` (0: none) is delivered and TL 1 takes
        the buffer's first part; an empty buffer passes ``part`` straight through (its
        level never flickers to 1 and back within one instant)."""
        if not self.items and self._held is None:
            self.takes += 1
            if part:
                self.arrived += 1
                return part
            self.empty_takes += 1
            return 0
        if part:
            self.put(part)
        return self.take()

    def take(self) -> int:
        """The part for TL 1 at a belt advance, or 0 when there is none."""
        self.takes += 1
        self._mark()
        if self.items:
            part = self.items.popleft()
            if self._held is not None:  # room again: the blocked part moves in
                held, ev = self._held
                self._held = None
                self.items.append(held)
                self.arrived += 1
                self.blocked_s += self.env.now - self._blocked_since
                ev.succeed()
            self._changed()
            return part
        if self._held is not None:  # capacity 0: handed over directly
            part, ev = self._held
            self._held = None
            self.arrived += 1
            self.blocked_s += self.env.now - self._blocked_since
            ev.succeed()
            return part
        self.empty_takes += 1
        return 0

    def mean_level(self) -> float:
        """Time-weighted mean level up to now."""
        now = self.env.now
        area = self._area + (now - self._last_change) * len(self.items)
        return area / now if now > 0 else float(len(self.items))

    def blocked_seconds(self) -> float:
        """Seconds the upstream section was blocked up to now."""
        if self._held is None:
            return self.blocked_s
        return self.blocked_s + self.env.now - self._blocked_since
