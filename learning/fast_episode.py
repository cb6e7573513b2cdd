"""The running episode of the Gymnasium adapter, stepped on integer codes.

:class:`FastEpisode` has the rules and random draws of :class:`learning.envs.CellEpisode`
(the readable reference, which the PettingZoo view uses) but keeps the state as
``(assembly bit mask, belt index)`` and steps it with a few integer operations on
:class:`learning.cell_tables.CellCode`, returning copies of cached arrays. The adapter's
tests drive it against the compiled kernel step by step.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from learning.cell_tables import DrawBuffer, state_cache
from learning.model import CellModel
from sbc.kernel.errors import InputError

StepTuple = tuple[np.ndarray, float, bool, bool, dict[str, Any]]


class FastEpisode:
    """State, cycle count and end of one episode (the attributes the renderers read).

    Args:
        model: The environment model.
    """

    def __init__(self, model: CellModel) -> None:
        self.model = model
        self.cache = state_cache(model.product, model.tls)  # shared by the product's envs
        self.code = code = self.cache.code
        self.draws = DrawBuffer(model.n_parts + 1)
        self.cycles = 0
        self.over = True
        #: What ended the episode: "complete", "forbidden", "truncated", or None.
        self.end: str | None = None
        #: (environment action, reward) of the last step, for rendering.
        self.last: tuple[int, float] | None = None
        self._started = False
        self._mask = 0  # bit mask of the mounted parts
        self._belt = 0
        m = model.n_parts + 1
        self._m = m
        self._shift = code.belts // m  # belt index of tl_1 .. tl_{c-1}
        self._weight = [m**k for k in range(model.tls)]
        self._belts = code.belts
        self._full = code.full
        self._rows = code.rows
        self._entries = self.cache.entries  # the hot path looks states up itself

    @property
    def state(self) -> tuple[int, ...] | None:
        """The current state vector (None before the first reset)."""
        return self.code.state(self._mask, self._belt) if self._started else None

    def reset(self, rng: np.random.Generator) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode: empty assembly, every TL uniform in 0..n (``tl_1`` first)."""
        draws, belt = self.draws, 0
        values = draws.values
        for weight in self._weight:  # tl_1 first
            belt += (values.pop() if values else draws.next(rng)) * weight
        self._belt = belt
        self._mask = 0
        self._started = True
        self.cycles = 0
        self.over = False
        self.end = None
        self.last = None
        entry = self._entries.get(belt)  # the empty assembly: key = belt
        obs, amask = self.cache.get(0, belt) if entry is None else entry
        return obs.copy(), {"action_mask": amask.copy(), "cycles": 0}

    def step(
        self, action: int, rng: np.random.Generator, max_cycles: int, forbidden_reward: float
    ) -> StepTuple:
        """Apply environment ``action`` (0 = None, k = Pick&Place on TL k; checked by the
        caller); the new part is drawn first, forbidden action or not.

        Raises:
            InputError: before the first reset or after the episode ended.
        """
        if self.over:
            raise InputError("step(): the episode is over (or never started); call reset() first")
        values = self.draws.values
        new = values.pop() if values else self.draws.next(rng)
        mask, belt = self._mask, self._belt
        if action:
            weight = self._weight[action - 1]
            part = belt // weight % self._m
            row = self._rows.get(mask)
            nxt = (self.code.row(mask) if row is None else row)[part]
            if nxt < 0:
                return self._forbidden(action, part, new, forbidden_reward)
            belt -= part * weight
            mask = nxt
        belt = new + self._m * (belt % self._shift)
        self._mask, self._belt = mask, belt
        self.cycles = cycles = self.cycles + 1
        entry = self._entries.get(mask * self._belts + belt)
        obs, amask = self.cache.get(mask, belt) if entry is None else entry
        info = {"action_mask": amask.copy(), "cycles": cycles, "forbidden": False, "new_part": new}
        if mask == self._full:
            self.over, self.end, self.last = True, "complete", (action, 1.0)
            return obs.copy(), 1.0, True, False, info
        truncated = cycles >= max_cycles
        if truncated:
            self.over, self.end = True, "truncated"
        self.last = (action, 0.0)
        return obs.copy(), 0.0, False, truncated, info

    def _forbidden(self, action: int, part: int, new: int, forbidden_reward: float) -> StepTuple:
        if part == 0:
            reason = f"TL {action} is empty (rule 6)"
        else:
            reason = self.code.reason(self._mask, part)
        self.cycles += 1
        self.over, self.end, self.last = True, "forbidden", (action, forbidden_reward)
        obs, amask = self.cache.get(self._mask, self._belt)
        info = {
            "action_mask": amask.copy(),
            "cycles": self.cycles,
            "forbidden": True,
            "new_part": new,
            "reason": reason,
        }
        return obs.copy(), forbidden_reward, True, False, info

    def action_mask(self) -> np.ndarray:
        """int8 mask over the ``c + 1`` environment actions (1 = permitted), a fresh copy."""
        if not self._started:
            raise InputError("action_mask(): call reset() first")
        return self.cache.get(self._mask, self._belt)[1].copy()
