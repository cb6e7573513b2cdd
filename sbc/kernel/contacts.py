"""Contact accounting shared by every backend that reports collisions: the named rules
that allow a contact, one event per contact, and the ledger that turns what a backend
sees step by step (or sample by sample) into those events.

Every pair of bodies in the cell is either checked or allowed by one of
:data:`ALLOWED_CONTACTS`, each as narrow as the task that needs it; the per-move rules
(``grasp``, ``support``) hold for one grasp or place move and the gripper command after
it, and end when the next move starts (so nothing a grasp allowed carries into a transit
move). Anything else that touches is a collision: the robot against itself (where the
backend checks it), against the cell (table, belt, station, obstacles) or a part, and a
held part against the cell, another part or the arm.

A contact is one :class:`CollisionEvent`, not one per physics step: a pair that touches
opens an event, touching again within the same move (contacts flicker between steps)
or continuing into the next move is the same event, and the event closes at the end of
a move in which the pair was apart at the last step. Each event carries its pair, its
depth (the deepest penetration while it lasted) and the belt cycle it began in, and is
logged once, at the end of the move it began in.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace

#: The rules that allow a contact, by name (what the README's contact table lists).
ALLOWED_CONTACTS: dict[str, str] = {
    "base-on-table": "the robot links fixed to its base stand on the table (always)",
    "held": "the held part and the gripper holding it (the links rigidly attached to "
    "the TCP link and the fingers), while it is held",
    "grasp": "the fingers and the handled part (the part held, or the part whose box "
    "holds the TCP at the move's start or end), during its grasp or place move and "
    "the gripper command after it",
    "support": "the held part and what it is lifted off or set down on (the belt at "
    "its TL, or the station and the mounted parts its mount pose rests on), during "
    "that grasp or place move and the gripper command after it",
}

#: Move kinds a contact can begin in.
MOVE_KINDS = ("transit", "grasp/place", "hold")


@dataclass(frozen=True)
class CollisionEvent:
    """One contact that no rule allows.

    Attributes:
        first: One body (a robot link, or ``part P (held)``).
        second: The other body.
        depth_m: Deepest penetration while the contact lasted (0 if only touching).
        cycle: Belt cycle (1-based, as the runtime counts) in which it began.
        move: The kind of move it began in: ``transit``, ``grasp/place`` or ``hold``.
    """

    first: str
    second: str
    depth_m: float
    cycle: int
    move: str

    def __str__(self) -> str:
        return (
            f"{self.first} - {self.second} ({1000 * self.depth_m:.1f} mm, cycle {self.cycle}, "
            f"{self.move} move)"
        )


class ContactLedger:
    """Turns a backend's per-step contacts into :class:`CollisionEvent` objects.

    Call :meth:`begin_move`, then :meth:`touch` for every pair found touching (at any
    step or sample of the move) and :meth:`end_move` with the pairs that still touch
    at its last step; :meth:`advance_cycle` when the belt advances.

    Args:
        log: Where each event is logged (one warning per event).
    """

    def __init__(self, log: logging.Logger) -> None:
        self._log = log
        self.cycle = 1
        self.events: list[CollisionEvent] = []
        self._open: dict[tuple[str, str], int] = {}  # pair -> index into events
        self._move = "hold"
        self._begun: list[int] = []

    def advance_cycle(self) -> None:
        """The belt advanced: later events begin in the next cycle."""
        self.cycle += 1

    def begin_move(self, kind: str) -> None:
        """A move of ``kind`` (one of :data:`MOVE_KINDS`) starts."""
        self._move = kind
        self._begun = []

    def touch(self, first: str, second: str, depth_m: float) -> None:
        """``first`` and ``second`` touch, ``depth_m`` deep, at some step of this move."""
        pair = (first, second)
        depth = max(0.0, float(depth_m))
        k = self._open.get(pair)
        if k is None:
            self._open[pair] = len(self.events)
            self._begun.append(len(self.events))
            self.events.append(CollisionEvent(first, second, depth, self.cycle, self._move))
        elif depth > self.events[k].depth_m:
            self.events[k] = replace(self.events[k], depth_m=depth)

    def end_move(self, still_touching: set[tuple[str, str]] | frozenset = frozenset()) -> None:
        """The move ends; pairs not in ``still_touching`` close their events."""
        for k in self._begun:
            self._log.warning("cycle %d: collision: %s", self.events[k].cycle, self.events[k])
        self._begun = []
        self._open = {p: k for p, k in self._open.items() if p in still_touching}
        self._move = "hold"

    def pairs(self, limit: int = 5) -> tuple[tuple[str, str], ...]:
        """The pairs of the first ``limit`` events, each pair once."""
        out: list[tuple[str, str]] = []
        for e in self.events:
            if (e.first, e.second) not in out and len(out) < limit:
                out.append((e.first, e.second))
        return tuple(out)
