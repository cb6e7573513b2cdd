"""The rule guard: refuse tasks and actions that the product rules forbid.

A forbidden task never reaches an interface: the process model calls these checks
before it transforms anything. The rules themselves are the kernel's
(:func:`sbc.kernel.mdp.forbidden_reason`); this module words them for actions and tasks.
"""

from __future__ import annotations

from collections.abc import Sequence

from sbc.kernel.errors import ForbiddenTaskError
from sbc.kernel.mdp import forbidden_reason, is_action, mount_violation, split_state
from sbc.kernel.product import Product
from sbc.kernel.tasks import Pick, Place, Task


def check_action(product: Product, tls: int, action: int, state: Sequence[int]) -> None:
    """Refuse a forbidden learned action (0 = None is always permitted).

    Raises:
        ForbiddenTaskError: for an empty TL, a mounted part, a precedence violation, or
            an action outside 0..c.
        CellError: for a malformed state vector.
    """
    why = forbidden_reason(product, tls, state, action)
    if why is not None:
        what = f"Pick&Place of TL {action}" if is_action(tls, action) else "action"
        raise ForbiddenTaskError(f"forbidden {what}: {why}")


def check_task(product: Product, tls: int, task: Task, state: Sequence[int]) -> None:
    """Refuse a ``pick`` or ``place`` that the rules forbid in ``state``.

    ``pick(tl, part)`` needs ``part`` on TL ``tl`` and mountable; ``place(part)`` needs
    ``part`` mountable. Other tasks are always permitted.

    Raises:
        ForbiddenTaskError: naming the task and the violated rule.
        CellError: for a malformed state vector.
    """
    mask, belt = split_state(product, tls, state)
    if isinstance(task, Pick):
        if not 1 <= task.tl <= tls:
            raise ForbiddenTaskError(f"forbidden {task!r}: no TL {task.tl} (1..{tls})")
        if belt[task.tl - 1] == 0:
            raise ForbiddenTaskError(f"forbidden {task!r}: TL {task.tl} is empty (rule 6)")
        if belt[task.tl - 1] != task.part:
            raise ForbiddenTaskError(
                f"forbidden {task!r}: TL {task.tl} holds part {belt[task.tl - 1]}"
            )
        why = mount_violation(product, task.part, mask)
    elif isinstance(task, Place):
        why = mount_violation(product, task.part, mask)
    else:
        return
    if why:
        raise ForbiddenTaskError(f"forbidden {task!r}: {why}")
