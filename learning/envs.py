"""Registration and the shared core of the Gymnasium and PettingZoo adapters.

Both adapters (:mod:`learning.gym_env`, :mod:`learning.pettingzoo_env`) are thin views of
one environment model, :class:`learning.model.CellModel` — the same T and R the compiled
kernel implements. What they share lives here, so the two views cannot drift apart:

- :func:`cell_settings` validates the constructor arguments (one-line ``sbc.kernel.errors``);
- :class:`CellEpisode` runs one episode: start state, new-part draws, cycle count,
  truncation at the cycle cap — the episode rules of :mod:`sbc.kernel.mdp`;
- :func:`render_ansi` and :func:`render_rgb` draw a state as text or as a small image.

This module does not import gymnasium or pettingzoo at module level: ``learning``'s
``__init__`` imports it only when gymnasium is installed, to call :func:`register`.

Random draws (documented so that a run can be replayed outside the adapter): the start
belt is ``rng.integers(0, n + 1, size=c)`` (``tl_1`` first); every step then draws one
``rng.integers(0, n + 1)`` for the part arriving on TL 1, *before* the action is checked,
so a forbidden step consumes a draw too (as the compiled kernel's loops do).
"""

from __future__ import annotations

import colorsys
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from learning.model import CellModel, StepResult, reward
from sbc.kernel.errors import ConfigError, InputError
from sbc.kernel.product import Product, load_product

#: Gymnasium id of the single-agent environment.
ENV_ID = "sbc/AssemblyCell-v0"
#: Entry point of :data:`ENV_ID` (a string, so registering imports nothing).
ENTRY_POINT = "learning.gym_env:AssemblyCellEnv"
#: Vector entry point of :data:`ENV_ID`: ``gymnasium.make_vec(ENV_ID, num_envs=...)`` builds
#: the compiled :class:`learning.vector_env.AssemblyCellVectorEnv`.
VECTOR_ENTRY_POINT = "learning.vector_env:AssemblyCellVectorEnv"
#: Gymnasium id and entry point of the line's environment (:mod:`learning.line_env`).
LINE_ENV_ID = "sbc/AssemblyLine-v0"
LINE_ENTRY_POINT = "learning.line_env:AssemblyLineEnv"
#: Render modes of both adapters (no "human": the cell has no display).
RENDER_MODES = ("ansi", "rgb_array")


def register() -> None:
    """Register :data:`ENV_ID` with gymnasium (idempotent).

    Called by ``import learning.gym_env`` (and by ``import learning`` once gymnasium is
    loaded); registering twice would only make gymnasium warn about overriding the id.
    """
    import gymnasium

    if ENV_ID not in gymnasium.registry:
        gymnasium.register(
            id=ENV_ID, entry_point=ENTRY_POINT, vector_entry_point=VECTOR_ENTRY_POINT
        )
    # the line's environment, imported only when made (learning.line_env)
    if LINE_ENV_ID not in gymnasium.registry:
        gymnasium.register(id=LINE_ENV_ID, entry_point=LINE_ENTRY_POINT)


# -- constructor arguments ---------------------------------------------------------------
@dataclass(frozen=True)
class CellSettings:
    """Validated constructor arguments of an adapter.

    Attributes:
        model: The environment model (product and number of TLs).
        max_cycles: Cycle cap; an episode still running after it is truncated.
        forbidden_reward: Finite reward of a forbidden action (the paper's -inf).
        render_mode: None, ``"ansi"`` or ``"rgb_array"``.
    """

    model: CellModel
    max_cycles: int
    forbidden_reward: float
    render_mode: str | None

    def apply(self, env: Any) -> None:
        """Set ``model``, ``max_cycles``, ``forbidden_reward`` and ``render_mode`` on an
        adapter (the attributes both the Gymnasium and the PettingZoo view expose)."""
        env.model = self.model
        env.max_cycles = self.max_cycles
        env.forbidden_reward = self.forbidden_reward
        env.render_mode = self.render_mode


def resolve_product(product: Product | str | Path | None) -> Product:
    """The product an adapter was given: a Product, a TOML path, or None (the default).

    Raises:
        ConfigError: for any other type.
        ProductError: for an unreadable or invalid TOML file.
    """
    if product is None:
        return load_product(None)[0]
    if isinstance(product, Product):
        return product
    if isinstance(product, (str, Path)):
        return load_product(product)[0]
    raise ConfigError(
        f"product: expected a Product, a TOML path or None, got {type(product).__name__}"
    )


def check_max_cycles(max_cycles: Any) -> int:
    """A positive integer cycle cap.

    Raises:
        ConfigError: otherwise (bool is rejected although it is an int).
    """
    if isinstance(max_cycles, bool) or not isinstance(max_cycles, (int, np.integer)):
        raise ConfigError(f"max_cycles: expected a positive integer, got {max_cycles!r}")
    if max_cycles < 1:
        raise ConfigError(f"max_cycles: expected a positive integer, got {max_cycles!r}")
    return int(max_cycles)


def check_forbidden_reward(forbidden_reward: Any) -> float:
    """A finite negative reward for forbidden actions.

    The paper's -inf is not allowed: it turns Q-updates and reward sums into NaN and
    breaks the Gymnasium checker's arithmetic; any finite negative value ends the
    episode just the same.

    Raises:
        ConfigError: for a non-number, a non-finite value or a value >= 0.
    """
    if isinstance(forbidden_reward, bool) or not isinstance(
        forbidden_reward, (int, float, np.integer, np.floating)
    ):
        raise ConfigError(f"forbidden_reward: expected a number, got {forbidden_reward!r}")
    value = float(forbidden_reward)
    if not math.isfinite(value) or value >= 0:
        raise ConfigError(
            f"forbidden_reward: expected a finite negative number "
            f"(it replaces the paper's -inf), got {forbidden_reward!r}"
        )
    return value


def check_render_mode(render_mode: Any) -> str | None:
    """None or one of :data:`RENDER_MODES`.

    Raises:
        ConfigError: otherwise.
    """
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise ConfigError(f"render_mode: expected None, 'ansi' or 'rgb_array', got {render_mode!r}")
    return render_mode


def cell_settings(
    tls: Any,
    product: Any,
    max_cycles: Any,
    forbidden_reward: Any,
    render_mode: Any,
) -> CellSettings:
    """Validate every constructor argument of an adapter (see :class:`CellSettings`).

    Raises:
        CellError: for a bad number of transfer locations.
        ProductError: for a bad product file.
        ConfigError: for every other bad argument.
    """
    model = CellModel(resolve_product(product), tls)  # validates tls (CellError)
    return CellSettings(
        model=model,
        max_cycles=check_max_cycles(max_cycles),
        forbidden_reward=check_forbidden_reward(forbidden_reward),
        render_mode=check_render_mode(render_mode),
    )


# -- one episode ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Outcome:
    """One step of an episode as the adapters report it.

    Attributes:
        result: The model's step result (next state, model reward, termination).
        reward: R of the step (:func:`learning.model.reward`), with the configured
            ``forbidden_reward`` for a forbidden action.
        truncated: True when the episode hit the cycle cap without terminating.
        reason: Why the action was forbidden, else None.
        new_part: The part drawn for TL 1 (unused when the action was forbidden).
    """

    result: StepResult
    reward: float
    truncated: bool
    reason: str | None
    new_part: int


class CellEpisode:
    """The running episode of an adapter: state, cycle count, and whether it is over.

    Args:
        model: The environment model.
    """

    def __init__(self, model: CellModel) -> None:
        self.model = model
        self.state: tuple[int, ...] | None = None
        self.cycles = 0
        self.over = True
        #: What ended the episode: "complete", "forbidden", "truncated", or None.
        self.end: str | None = None
        #: (environment action, reward) of the last step, for rendering.
        self.last: tuple[int, float] | None = None

    def reset(self, rng: np.random.Generator) -> tuple[int, ...]:
        """Start an episode: empty assembly, every TL uniform in 0..n (one vector draw)."""
        self.state = self.model.start_state(rng)
        self.cycles = 0
        self.over = False
        self.end = None
        self.last = None
        return self.state

    def step(
        self, action: int, rng: np.random.Generator, max_cycles: int, forbidden_reward: float
    ) -> Outcome:
        """Apply environment ``action`` (0 = None, k = Pick&Place on TL k).

        Raises:
            InputError: before the first reset or after the episode ended.
        """
        if self.state is None or self.over:
            raise InputError("step(): the episode is over (or never started); call reset() first")
        # Draw before checking the action: one draw per step, forbidden or not, as the
        # kernel's loops do, so a seeded run is easy to replay.
        new_part = int(rng.integers(0, self.model.n_parts + 1))
        reason = self.model.forbidden_reason(self.state, action)
        result = self.model.step(self.state, action, new_part)
        self.state = result.state
        self.cycles += 1
        r = reward(result, forbidden_reward)
        truncated = not result.terminated and self.cycles >= max_cycles
        if result.terminated or truncated:
            self.over = True
            if result.forbidden:
                self.end = "forbidden"
            else:
                self.end = "complete" if result.terminated else "truncated"
        self.last = (action, r)
        return Outcome(result, r, truncated, reason, new_part)

    def action_mask(self) -> np.ndarray:
        """int8 mask over the ``c + 1`` environment actions (1 = permitted)."""
        if self.state is None:
            raise InputError("action_mask(): call reset() first")
        return self.model.permitted_actions(self.state).astype(np.int8)


# -- rendering -----------------------------------------------------------------------------
class EpisodeView(Protocol):
    """What the renderers read of a running episode (:class:`CellEpisode` or the Gymnasium
    adapter's :class:`learning.fast_episode.FastEpisode`)."""

    model: CellModel
    cycles: int
    end: str | None
    last: tuple[int, float] | None

    @property
    def state(self) -> tuple[int, ...] | None: ...


def _require_state(state: tuple[int, ...] | None) -> tuple[int, ...]:
    if state is None:
        raise InputError("render(): call reset() first")
    return state


def render_ansi(episode: EpisodeView, max_cycles: int) -> str:
    """A text picture of the assembly station and the belt.

    Example (8 parts, 3 TLs)::

        station  1 2 . . . 6 . .   (3/8 mounted)
        belt  -> 5 . 7 ->          (tl_1 .. tl_3; parts leave after tl_3)
        cycle 4/1000  last: pick_place:2, reward 0.0
    """
    model = episode.model
    state = _require_state(episode.state)
    n = model.n_parts
    width = len(str(n))

    def cell(p: int) -> str:
        return (str(p) if p else ".").rjust(width)

    mounted = sum(1 for p in state[:n] if p)
    station = " ".join(cell(p) for p in state[:n])
    belt = " ".join(cell(p) for p in state[n:])
    if episode.last is None:
        last = "last: -"
    else:
        a, r = episode.last
        last = f"last: {'none' if a == 0 else f'pick_place:{a}'}, reward {r}"
    end = f"  episode {episode.end}" if episode.end else ""
    return (
        f"station  {station}   ({mounted}/{n} mounted)\n"
        f"belt  -> {belt} ->   (tl_1 .. tl_{model.tls}; parts leave after tl_{model.tls})\n"
        f"cycle {episode.cycles}/{max_cycles}  {last}{end}\n"
    )


_CELL = 26  # pixels per cell: room for a two-digit number and a border
_GAP = 6  # pixels between and around the rows
_BG = (255, 255, 255)
_EMPTY = (70, 70, 70)
_SLOT = (215, 215, 215)
_STATUS = {
    None: (200, 200, 200),
    "complete": (40, 170, 60),
    "forbidden": (210, 40, 40),
    "truncated": (230, 160, 30),
}


def part_colour(part: int, n_parts: int) -> tuple[int, int, int]:
    """A distinct RGB colour per part number (hues evenly spaced around the wheel)."""
    r, g, b = colorsys.hsv_to_rgb((part - 1) / max(1, n_parts), 0.55, 0.95)
    return (int(r * 255), int(g * 255), int(b * 255))


def render_rgb(episode: EpisodeView) -> np.ndarray:
    """A small ``(H, W, 3)`` uint8 picture, drawn with Pillow (no display).

    Top row: the assembly station, one slot per part 1..n — the part's colour and
    number when mounted, light grey with a grey number when not. Bottom row: the belt,
    ``tl_1`` on the left — the colour and number of the part on each TL, dark grey when
    empty. A strip at the bottom shows how the episode ended: grey running, green
    complete, red forbidden action, orange truncated.
    """
    from PIL import Image, ImageDraw, ImageFont

    model = episode.model
    state = _require_state(episode.state)
    n, c = model.n_parts, model.tls
    cols = max(n, c)
    height = _GAP + _CELL + _GAP + _CELL + _GAP + 4
    width = _GAP + cols * (_CELL + 2) - 2 + _GAP
    img = Image.new("RGB", (width, height), _BG)
    draw = ImageDraw.Draw(img)
    font = ImageFont.load_default()

    def cell(x: int, y: int, fill: tuple[int, int, int], number: int, ink: Any) -> None:
        draw.rectangle([x, y, x + _CELL - 1, y + _CELL - 1], fill=fill, outline=(0, 0, 0), width=2)
        if ink is not None:
            draw.text((x + _CELL / 2, y + _CELL / 2), str(number), fill=ink, font=font, anchor="mm")

    for p in range(1, n + 1):
        x = _GAP + (p - 1) * (_CELL + 2)
        if state[p - 1]:
            cell(x, _GAP, part_colour(p, n), p, (0, 0, 0))
        else:
            cell(x, _GAP, _SLOT, p, (150, 150, 150))
    y = _GAP + _CELL + _GAP
    for k in range(c):
        x = _GAP + k * (_CELL + 2)
        part = state[n + k]
        if part:
            cell(x, y, part_colour(part, n), part, (0, 0, 0))
        else:
            cell(x, y, _EMPTY, 0, None)
    draw.rectangle([0, height - 4, width, height], fill=_STATUS[episode.end])
    return np.asarray(img, dtype=np.uint8).copy()


def render(episode: EpisodeView, render_mode: str | None, max_cycles: int) -> Any:
    """Render in ``render_mode``; None when no render mode was chosen."""
    if render_mode == "ansi":
        return render_ansi(episode, max_cycles)
    if render_mode == "rgb_array":
        return render_rgb(episode)
    return None
