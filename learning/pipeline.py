"""From a trained learner to a control model: the learner-side glue of the CM layer."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from control_models.model import ControlModel, build_control_model
from control_models.strategy import table_from_actions
from learning.kernel import ST_STEPS
from learning.trainer import Learner
from sbc.kernel.mdp import state_space

if TYPE_CHECKING:
    from learning.exact import ExactEvaluation
    from learning.time_exact import TimedEvaluation


def full_state_policy(learner: Learner):  # noqa: ANN201
    """The learner's overall strategy as a function of a full state vector."""
    n = learner.n_parts

    def policy(state: tuple[int, ...]) -> int:
        return learner.action(learner.product.mask_of(state), state[n:])

    return policy


def agent_policies(learner: Learner):  # noqa: ANN201
    """Each agent's strategy on its reduced state ``[a_1..a_n, tl_i]`` (multi only)."""
    n = learner.n_parts

    def make(agent: int):  # noqa: ANN202
        def policy(state: tuple[int, ...]) -> int:
            return learner.agent_action(agent, learner.product.mask_of(state), state[n])

        return policy

    return [make(i + 1) for i in range(learner.tls)]


def _defers(learner: Learner) -> bool:
    """c agents of the default learner: their states are not the paper's ``[a, tl_i]``,
    so the file keeps the overall strategy only (and their state counts)."""
    return learner.config.arbiter == "defer"


def learner_record(learner: Learner) -> dict[str, Any]:
    """What a control model records about how it was learned."""
    cfg = learner.config.to_dict()
    cfg["episodes"] = learner.episode
    rec: dict[str, Any] = {
        **cfg,
        "agents_count": learner.tls if learner.multi else 1,
        "steps": int(learner.stats[ST_STEPS]),
        "explored_states": learner.explored_states,
    }  # no wall-clock figures: the same seed must give the same file
    if learner.config.preset != "paper":
        rec["budget"] = {"unit": learner.unit, "total": learner.budget}
    return rec


def control_model_from_learner(
    learner: Learner, metadata: dict[str, Any] | None = None, seed: int | None = None
) -> ControlModel:
    """Write down the learner's overall strategy (and, for c agents, each agent's)."""
    space = state_space(learner.product, learner.tls)
    table = table_from_actions(
        space, learner.dense_actions(), "the learned strategy", learner.timing
    )
    return build_control_model(
        learner.product,
        learner.tls,
        full_state_policy(learner),
        table=table,
        seed=learner.config.seed if seed is None else seed,
        learner=learner_record(learner),
        agent_policies=agent_policies(learner) if learner.multi and not _defers(learner) else None,
        metadata=metadata,
    )


@dataclass(frozen=True)
class Learned:
    """A finished run: its control model and the figures every front end prints.

    Attributes:
        control_model: The strategy written down (``metadata`` holds the evaluation).
        evaluation: The exact evaluation of the strategy (cycles or time objective).
        optimum: The exact optimum of the cell (None beyond the solver's reach).
        figures: ``success_probability``, ``mean_cycles`` (``mean_seconds``),
            optimum and ``gap`` as ``sbc learn`` prints them.
    """

    control_model: ControlModel
    evaluation: ExactEvaluation | TimedEvaluation
    optimum: float | None
    figures: dict[str, Any]


def cell_optimum(learner: Learner) -> float | None:
    """The exact optimum of the learner's cell and objective (None if out of reach)."""
    if learner.timing is not None:
        from learning.time_solver import time_optimum_if_feasible

        return time_optimum_if_feasible(learner.product, learner.tls, learner.timing)
    from learning.solver import optimum_if_feasible

    return optimum_if_feasible(learner.product, learner.tls)


def finish(learner: Learner, optimum: float | None) -> Learned:
    """Evaluate a trained learner exactly and write its control model, with the
    evaluation and the optimum in its metadata (what ``sbc learn`` writes)."""
    final = learner.evaluate_exact()
    timing = learner.timing
    # evaluate_exact evaluates on the time-aware model exactly when the learner has a timing.
    metadata: dict[str, Any] = {"evaluation": final.record()}
    if timing is not None:
        metadata.update(optimal_mean_seconds=optimum, timing=timing.to_dict())
    else:
        metadata["optimal_mean_cycles"] = optimum
    figures = final.figures(optimum)
    cm = control_model_from_learner(learner, metadata=metadata)
    return Learned(cm, final, optimum, figures)


def curve_png(learner: Learner, optimum: float | None) -> bytes:
    """The learning curve of a trained learner as ``sbc learn --curve`` draws it."""
    from learning.plots import learning_curve_png

    title = f"{learner.product.name}, c = {learner.tls}, {learner.config.agents} agent(s)"
    if learner.timing is not None:
        title += f", seconds ({learner.timing.belt.mode} belt)"
    return learning_curve_png(learner.curve, optimum, title)
