"""The line as a ``gymnasium.Env``: learning where no closed-form T exists.

``gymnasium.make("sbc/AssemblyLine-v0", tls=3)`` works after ``import learning`` (with
gymnasium loaded) or ``import learning.line_env``.
Each step runs the discrete-event model of the line (:class:`line_models.Line`) from one
decision of the robot to the next, so the environment has whatever the line file says:
Poisson arrivals, a finite upstream buffer, a replayed trace, a continuous belt, robot
times planned from where the robot is.

- Observation: the state vector ``[a_1..a_n, tl_1..tl_c]`` in ``MultiDiscrete([n+1] *
  (n+c))``; with ``observe_buffer=True`` the upstream buffer's level (0..capacity) is
  appended (one more entry of ``capacity + 1`` values).
- Action: ``Discrete(c + 1)``; 0 = None, k = Pick&Place from TL k.
- Reward: minus the seconds the step took (decision to decision), so the return of an
  episode is minus its seconds per module. A forbidden action terminates the episode
  with ``forbidden_reward`` (default -3600: worse than any module) and leaves the line
  as it was.
- Episode: one module; terminated when it is complete, truncated after ``max_cycles``
  decisions. ``info``: ``action_mask``, ``cycles``; after a step ``seconds``,
  ``robot_s``, ``shifts`` (what a semi-MDP learner discounts by), ``forbidden`` and, for a
  forbidden action, ``reason``.
- Reset: ``reset(seed=s)`` starts a new line seeded with ``s`` (every draw of the line
  derives from it, see :mod:`line_models.sim`). ``reset()`` without a seed goes on with
  the next module of the running line (the belt as the last module left it, as in a
  real line) after a completed module; after a truncated or forbidden episode it starts
  a new line seeded from ``np_random``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from learning.envs import (
    LINE_ENTRY_POINT,
    LINE_ENV_ID,
    check_forbidden_reward,
    check_max_cycles,
    resolve_product,
)
from line_models import Line, LineConfig, load_line
from sbc.kernel.errors import ConfigError, InputError
from sbc.kernel.mdp import CellModel
from sbc.kernel.product import Product
from sbc.kernel.timing import CellTiming, RobotClock

#: Reward of a forbidden action: an hour of the line, worse than any module.
LINE_FORBIDDEN_REWARD = -3600.0


def register_line() -> None:
    """Register :data:`LINE_ENV_ID` with gymnasium (idempotent)."""
    if LINE_ENV_ID not in gym.registry:
        gym.register(id=LINE_ENV_ID, entry_point=LINE_ENTRY_POINT)


def default_timing(product: Product, tls: int, layout: str | Path | None = None,
                   robot: str = "panda") -> CellTiming:  # fmt: skip
    """The timing of a cell layout (default: the built-in one) from its process model."""
    from process_models import ProcessModel
    from process_models.timing import cell_timing

    return cell_timing(ProcessModel.create(product, tls, robot=robot, layout_path=layout))


class AssemblyLineEnv(gym.Env[np.ndarray, np.int64]):
    """One robot deciding at each decision epoch of the line (see the module doc).

    Args:
        tls: Transfer locations c.
        product: A Product, a product TOML path, or None (the paper's module).
        timing: Belt clock and task times; None: the default layout's, from its process
            model.
        line: A :class:`line_models.LineConfig`, a line TOML path, or None (the paper's
            feed).
        clock: The robot's clock (default: the timing's tables).
        observe_buffer: Append the buffer level to the observation.
        max_cycles: Decisions after which an episode is truncated.
        forbidden_reward: Reward of a forbidden action (finite, negative).

    Raises:
        InputError: for bad arguments (one line naming the argument).
    """

    metadata: dict[str, Any] = {"render_modes": ["ansi"], "render_fps": 4}

    def __init__(
        self,
        tls: int = 3,
        product: Product | str | Path | None = None,
        timing: CellTiming | None = None,
        line: LineConfig | str | Path | None = None,
        clock: RobotClock | None = None,
        observe_buffer: bool = False,
        max_cycles: int = 1000,
        forbidden_reward: float = LINE_FORBIDDEN_REWARD,
        render_mode: str | None = None,
    ) -> None:
        self.product = resolve_product(product)
        self.model = CellModel(self.product, tls)
        n, c = self.model.n_parts, self.model.tls
        self.timing = timing if timing is not None else default_timing(self.product, c)
        if self.timing.tls != c or self.timing.n_parts != n:
            raise ConfigError(f"timing {self.timing.source!r}: made for another cell than c = {c}")
        if line is None or isinstance(line, str | Path):
            line = load_line(line, n)
        if not isinstance(line, LineConfig):
            raise ConfigError(f"line: expected a LineConfig, a TOML path or None, got {line!r}")
        if render_mode not in (None, "ansi"):
            raise ConfigError(f"render_mode: expected None or 'ansi', got {render_mode!r}")
        self.config = line
        self.clock = clock
        self.observe_buffer = bool(observe_buffer)
        self.max_cycles = check_max_cycles(max_cycles)
        self.forbidden_reward = check_forbidden_reward(forbidden_reward)
        self.render_mode = render_mode
        nvec = [n + 1] * (n + c)
        if self.observe_buffer:
            nvec.append(line.buffer_capacity + 1)
        self.observation_space = spaces.MultiDiscrete(nvec, dtype=np.int64)
        self.action_space = spaces.Discrete(c + 1)
        self.line: Line | None = None
        self.state: tuple[int, ...] | None = None
        self.cycles = 0
        self._over = True
        self._completed = False
        self._pending: tuple[int, ...] | None = None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode (a module): see the module doc for what a seed changes."""
        super().reset(seed=seed)
        if seed is not None or self.line is None or not self._completed:
            line_seed = int(seed) if seed is not None else int(self.np_random.integers(2**62))
            self.line = Line(self.product, self.model.tls, self.timing, self.config, line_seed,
                             self.clock)  # fmt: skip
            self.state = self.line.begin()
        else:  # the next module of the running line
            self.state = self._pending
        self.cycles = 0
        self._over = False
        self._completed = False
        return self._obs(), self._info()

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """Run the line from this decision to the next (see the module doc).

        Raises:
            InputError: for an action outside the space, or stepping an ended episode.
        """
        if not self.action_space.contains(action):
            raise InputError(f"step(): expected an action in 0..{self.model.tls}, got {action!r}")
        if self._over or self.line is None or self.state is None:
            raise InputError("step(): the episode is over (or never started); call reset() first")
        a = int(action)
        self.cycles += 1
        if not self.line.permitted(a):
            reason = self.model.forbidden_reason(self.state, a)
            self._over = True
            info = {**self._info(), "forbidden": True, "reason": reason, "seconds": 0.0,
                    "robot_s": 0.0, "shifts": 0}  # fmt: skip
            return self._obs(), self.forbidden_reward, True, False, info
        out = self.line.act(a)
        n = self.model.n_parts
        if out.completed:  # show the finished module on the belt the step ends with
            self.state = tuple(range(1, n + 1)) + tuple(out.state[n:])
            self._completed = True
        else:
            self.state = out.state
        self._pending = out.state
        truncated = not out.completed and self.cycles >= self.max_cycles
        self._over = out.completed or truncated
        info = {**self._info(), "forbidden": False, "seconds": out.seconds,
                "robot_s": out.robot_s, "shifts": out.shifts}  # fmt: skip
        return self._obs(), -float(out.seconds), out.completed, truncated, info

    def render(self) -> str | None:
        """The state, the buffer and the line clock as text (``"ansi"``)."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='ansi'")
            return None
        if self.state is None or self.line is None:
            raise InputError("render(): call reset() first")
        n = self.model.n_parts
        mounted = " ".join(str(p) if p else "." for p in self.state[:n])
        belt = " ".join(str(p) if p else "." for p in self.state[n:])
        return (
            f"station {mounted}  belt -> {belt} ->  buffer {self.line.buffer.level}/"
            f"{self.line.buffer.capacity}  t = {self.line.env.now:.1f} s  "
            f"modules {len(self.line.count.completions_s)}\n"
        )

    def action_masks(self) -> np.ndarray:
        """The permitted actions of the current state (int8)."""
        if self.state is None:
            raise InputError("action_masks(): call reset() first")
        if self._over or self.line is None:  # nothing is pending: no action is open
            return np.zeros(self.model.n_actions, dtype=np.int8)
        return np.array([self.line.permitted(a) for a in range(self.model.n_actions)], np.int8)

    def _obs(self) -> np.ndarray:
        values = list(self.state or ())
        if self.observe_buffer:
            level = self.line.buffer.level if self.line is not None else 0
            values.append(min(level, self.config.buffer_capacity))
        return np.array(values, dtype=np.int64)

    def _info(self) -> dict[str, Any]:
        return {"action_mask": self.action_masks(), "cycles": self.cycles}


register_line()  # importing the adapter makes gymnasium.make("sbc/AssemblyLine-v0") work
