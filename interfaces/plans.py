"""Reading a :class:`~sbc.kernel.contracts.MotionPlan` as it plays: when each step starts,
which task it carries out, and how to name tasks and actions for people.

Viewers and recordings show "cycle 7 - Pick&Place TL 2 (part 3) - place part 3" while
a plan runs. A plan is grouped by task (:class:`~sbc.kernel.contracts.TaskMotion`), so
every step's task is known, not guessed. Times are plan time: the sum of the segment
durations before a step (gripper commands take no plan time; a backend adds its own
gripper and settling time).
"""

from __future__ import annotations

from dataclasses import dataclass

from sbc.kernel.contracts import GripperCommand, MotionPlan, Step
from sbc.kernel.tasks import Move, Pick, Place, Stop, Task, Wait


@dataclass(frozen=True)
class ScheduledStep:
    """One step of a plan with its place in the plan.

    Attributes:
        start_s: Plan time at which the step starts.
        step: The segment or gripper command.
        task_index: Index into ``plan.tasks`` of the task the step carries out.
    """

    start_s: float
    step: Step
    task_index: int

    @property
    def duration_s(self) -> float:
        """Plan time the step takes (0 for a gripper command)."""
        return 0.0 if isinstance(self.step, GripperCommand) else float(self.step.duration_s)


def timeline(plan: MotionPlan) -> tuple[ScheduledStep, ...]:
    """The steps of ``plan`` in execution order, with their start times and tasks."""
    out: list[ScheduledStep] = []
    t = 0.0
    for i, motion in enumerate(plan.motions):
        for step in motion.steps:
            scheduled = ScheduledStep(t, step, i)
            out.append(scheduled)
            t += scheduled.duration_s
    return tuple(out)


def task_at(steps: tuple[ScheduledStep, ...], time_s: float) -> int:
    """The task index of the step running at plan time ``time_s``: the last step that
    has started (-1 for no steps). Before the first step: the first step's task."""
    current = steps[0].task_index if steps else -1
    for s in steps:
        if s.start_s > time_s + 1e-9:
            break
        current = s.task_index
    return current


def describe_task(task: Task) -> str:
    """A task for people: ``move above TL 2``, ``pick part 3 from TL 2``, ..."""
    if isinstance(task, Move):
        if task.target == "home":
            return "move home"
        kind, _, num = task.target.partition(":")
        return f"move above TL {num}" if kind == "tl" else f"move above the station (part {num})"
    if isinstance(task, Pick):
        return f"pick part {task.part} from TL {task.tl}"
    if isinstance(task, Place):
        return f"place part {task.part}"
    if isinstance(task, Wait):
        return "wait" if task.cycles == 1 else f"wait {task.cycles} cycles"
    if isinstance(task, Stop):
        return "stop (home)"
    return task.kind


def describe_action(action: int, state: tuple[int, ...], n_parts: int) -> str:
    """A learned action for people: ``Pick&Place TL 2 (part 3)``, ``None (wait)``,
    ``stop`` (the final stop, action -1)."""
    if action < 0:
        return "stop"
    if action == 0:
        return "None (wait)"
    belt = state[n_parts:]
    part = belt[action - 1] if 0 < action <= len(belt) else 0
    return f"Pick&Place TL {action}" + (f" (part {part})" if part > 0 else "")
