"""Control models (CM layer): a strategy table plus the task sequence of formula (2).

A control model is data: what to do in every state the strategy can meet, and, for one
seeded rollout, the trace of (state, action) tuples (formula (1)) rendered as basic tasks
(formula (2)). Nothing here knows how the strategy was learned.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from control_models.strategy import table_from_policy
from sbc.kernel.errors import ControlModelError
from sbc.kernel.feed import PartFeed
from sbc.kernel.mdp import DEFAULT_MAX_CYCLES, CellModel, State, feasible_masks
from sbc.kernel.product import Product
from sbc.kernel.tasks import Stop, Task, action_tasks

FORMAT = "sbc.control-model/1"
CANCEL = "cancel"


def action_names(tls: int) -> list[str]:
    """Names of the actions 0..c as written in the file."""
    return ["none"] + [f"pick_place:{k}" for k in range(1, tls + 1)]


@dataclass
class ControlModel:
    """A control model.

    Attributes:
        product: The product it assembles.
        tls: Number of transfer locations c of the cell it was made for.
        strategy: ``{state vector: action}`` over every non-target state it can meet.
        sequence: Basic tasks of one seeded rollout, ending with ``stop``.
        trace: That rollout's ``(state, action)`` tuples; the last action is ``"cancel"``.
        learner: How it was learned (agents, episodes, seed, hyper-parameters).
        agent_strategies: For c agents: each agent's own ``{[a_1..a_n, tl_i]: 0|1}``.
        metadata: Further figures (evaluation, optimum) recorded when it was written.
    """

    product: Product
    tls: int
    strategy: dict[State, int]
    sequence: tuple[Task, ...]
    trace: list[tuple[State, int | str]]
    learner: dict[str, Any] = field(default_factory=dict)
    agent_strategies: list[dict[State, int]] | None = None
    metadata: dict[str, Any] = field(default_factory=dict)

    def save(self, path: str | Path) -> None:
        """Write the control model atomically as strict JSON (``sbc learn --out``'s bytes)."""
        from control_models.io import save_control_model

        save_control_model(self, path)

    @classmethod
    def load(cls, path: str | Path) -> ControlModel:
        """Load and validate a control-model file."""
        from control_models.io import load_control_model

        return load_control_model(path)

    @property
    def model(self) -> CellModel:
        """The environment model of its product and belt."""
        return CellModel(self.product, self.tls)

    def action_for(self, state: State | list[int]) -> int:
        """The strategy's action in ``state``.

        Raises:
            ControlModelError: if the state is not in the strategy table.
        """
        key = tuple(int(x) for x in state)
        try:
            return self.strategy[key]
        except KeyError:
            raise ControlModelError(
                f"state {list(key)} is not in the control model's strategy table"
            ) from None


def rollout(
    model: CellModel,
    policy: Callable[[State], int],
    seed: int,
    max_cycles: int = DEFAULT_MAX_CYCLES,
) -> list[tuple[State, int | str]]:
    """The (state, action) trace of formula (1) for one episode fed by ``PartFeed(seed)``.

    Raises:
        ControlModelError: if the policy picks a forbidden action or exceeds ``max_cycles``.
    """
    feed = PartFeed(model.n_parts, model.tls, seed)
    state = model.make_state(0, feed.initial())
    trace: list[tuple[State, int | str]] = []
    for _ in range(max_cycles):
        if model.is_target(state):
            trace.append((state, CANCEL))
            return trace
        action = policy(state)
        res = model.step(state, action, feed.next_part())
        if res.forbidden:
            reason = model.forbidden_reason(state, action)
            raise ControlModelError(
                f"strategy picks forbidden action {action} in {list(state)}: {reason}"
            )
        trace.append((state, action))
        state = res.state
    raise ControlModelError(
        f"the strategy did not complete the assembly in the rollout with seed {seed} within "
        f"{max_cycles} cycles; train longer (more episodes)"
    )


def sequence_from_trace(model: CellModel, trace: list[tuple[State, int | str]]) -> tuple[Task, ...]:
    """Formula (1) -> formula (2): Pick&Place -> move, pick, move, place; None -> wait;
    the target -> stop."""
    tasks: list[Task] = []
    for state, action in trace:
        if action == CANCEL:
            tasks.append(Stop())
        else:
            tasks.extend(action_tasks(int(action), state[model.n_parts :]))
    return tuple(tasks)


def build_control_model(
    product: Product,
    tls: int,
    policy: Callable[[State], int],
    *,
    seed: int,
    learner: dict[str, Any] | None = None,
    agent_policies: list[Callable[[State], int]] | None = None,
    metadata: dict[str, Any] | None = None,
    table: dict[State, int] | None = None,
) -> ControlModel:
    """Write down a strategy as a control model.

    Args:
        product: The product.
        tls: Transfer locations c.
        policy: The overall strategy on full state vectors.
        seed: Seed of the rollout whose task sequence is recorded.
        learner: Learner description to record.
        agent_policies: For c agents, each agent's strategy on ``[a_1..a_n, tl_i]``;
            tabulated over every feasible reduced state.
        metadata: Extra figures to record.
        table: The strategy's table over every state it can meet, if already derived
            (e.g. by :func:`control_models.strategy.table_from_actions`); else derived
            here from ``policy``.

    Raises:
        ControlModelError: if the strategy picks a forbidden action somewhere it can reach.
    """
    model = CellModel(product, tls)
    if table is None:
        table = table_from_policy(product, tls, policy)
    trace = rollout(model, lambda s: table[s], seed)
    agents = None
    if agent_policies is not None:
        one = CellModel(product, 1)
        agents = [
            {
                one.make_state(mask, (part,)): int(pol(one.make_state(mask, (part,))))
                for mask in feasible_masks(product)
                if mask != product.full_mask
                for part in range(product.n_parts + 1)
            }
            for pol in agent_policies
        ]
    return ControlModel(
        product=product,
        tls=tls,
        strategy=table,
        sequence=sequence_from_trace(model, trace),
        trace=trace,
        learner=dict(learner or {}),
        agent_strategies=agents,
        metadata=dict(metadata or {}),
    )
