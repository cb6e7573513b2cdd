"""Reading a :class:`~sbc.kernel.contracts.MotionPlan` as it plays: which task a step belongs to,
when it starts, and how to name tasks and actions for people.

Viewers and recordings show "cycle 7 - Pick&Place TL 2 (part 3) - place part 3" while
a plan runs. A plan carries its tasks and its steps, not which step belongs to which
task, so :func:`timeline` labels them by the shape every plan of a basic task has:
``move`` and ``stop`` are transit segments, ``pick`` and ``place`` are grasp/place moves
(``contact_move``) around their gripper command (plus the transit to the point above, if
the robot was elsewhere), ``wait`` has no steps. Times are plan time: the sum of the
segment durations before a step (gripper commands take no plan time; a backend adds its
own gripper and settling time).
"""

from __future__ import annotations

from dataclasses import dataclass

from sbc.kernel.contracts import GripperCommand, MotionPlan, TrajectorySegment, is_contact_move
from sbc.kernel.tasks import Move, Pick, Place, Stop, Task, Wait


@dataclass(frozen=True)
class TimedStep:
    """One step of a plan with its place in the plan.

    Attributes:
        start_s: Plan time at which the step starts.
        step: The segment or gripper command.
        task_index: Index into ``plan.tasks`` of the task the step carries out (-1 for
            a plan without tasks).
    """

    start_s: float
    step: TrajectorySegment | GripperCommand
    task_index: int

    @property
    def duration_s(self) -> float:
        """Plan time the step takes (0 for a gripper command)."""
        return 0.0 if isinstance(self.step, GripperCommand) else float(self.step.duration_s)


def _grasping(task: Task) -> bool:
    return isinstance(task, Pick | Place)


def timeline(plan: MotionPlan) -> tuple[TimedStep, ...]:
    """The steps of ``plan`` with their start times and tasks (see the module docstring).

    A step that fits none of the remaining tasks' shapes stays with the current task,
    so every step is labelled and the labels never go backwards.
    """
    tasks = plan.tasks
    out: list[TimedStep] = []
    i = 0  # current task
    touched = False  # the current pick/place has had its grasp moves
    t = 0.0
    for step in plan.steps:
        contact = isinstance(step, GripperCommand) or is_contact_move(step)
        if tasks:
            if contact:
                # A grasp move belongs to the next pick or place (from the current one on).
                if not _grasping(tasks[i]):
                    j = next((k for k in range(i + 1, len(tasks)) if _grasping(tasks[k])), i)
                    if j != i:
                        i, touched = j, False
                touched = touched or _grasping(tasks[i])
            elif (_grasping(tasks[i]) and touched) or isinstance(tasks[i], Wait):
                # A transit after a grasp: the next move or stop.
                j = next((k for k in range(i + 1, len(tasks)) if not _grasping(tasks[k])), i)
                i, touched = j, False
        timed = TimedStep(t, step, i if tasks else -1)
        out.append(timed)
        t += timed.duration_s
    return tuple(out)


def task_at(steps: tuple[TimedStep, ...], time_s: float) -> int:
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
