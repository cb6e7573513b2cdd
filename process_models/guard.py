"""The rule guard: refuse tasks and actions that the product rules forbid.

A forbidden task never reaches an interface: the process model calls these checks
before it transforms anything. Rules (paper, Section 3.1): a Pick&Place is forbidden
when its TL is empty (rule 6), its part is already mounted (rule 5), or a precedence
rule is violated (rules 1-4).
"""

from __future__ import annotations

from collections.abc import Sequence

from sbc.errors import CellError, ForbiddenTaskError
from sbc.product import Product
from sbc.tasks import Pick, Place, Task


def split_state(product: Product, tls: int, state: Sequence[int]) -> tuple[int, tuple[int, ...]]:
    """Validate a state vector ``[a_1..a_n, tl_1..tl_c]``; return (mounted mask, TL parts).

    Raises:
        CellError: for a wrong length or values outside their ranges.
    """
    n = product.n_parts
    values = tuple(state)
    if len(values) != n + tls or not all(type(v) is int or hasattr(v, "__index__") for v in values):
        raise CellError(f"state vector: expected {n + tls} integers (n={n}, c={tls}), got {values}")
    mask = 0
    for p, a in enumerate(values[:n], start=1):
        if int(a) not in (0, p):
            raise CellError(f"state vector: a_{p} must be 0 or {p}, got {a}")
        if a:
            mask |= 1 << (p - 1)
    belt = tuple(int(v) for v in values[n:])
    for k, part in enumerate(belt, start=1):
        if not 0 <= part <= n:
            raise CellError(f"state vector: tl_{k} must be a part number 0..{n}, got {part}")
    return mask, belt


def mount_violation(product: Product, part: int, mask: int) -> str | None:
    """Why ``part`` may not be mounted on an assembly holding ``mask`` (None if it may)."""
    if product.can_mount(part, mask):
        return None
    if not 1 <= part <= product.n_parts:
        return f"part {part} is not a part of {product.name!r} (1..{product.n_parts})"
    if mask & (1 << (part - 1)):
        return f"part {part} is already mounted (rule 5)"
    need = product.prerequisite_masks[part - 1] & ~mask
    missing = [p for p in range(1, product.n_parts + 1) if need & (1 << (p - 1))]
    return f"part {part} needs parts {missing} mounted first (precedence)"


def check_action(product: Product, tls: int, action: int, state: Sequence[int]) -> None:
    """Refuse a forbidden learned action (0 = None is always permitted).

    Raises:
        ForbiddenTaskError: for an empty TL, a mounted part, a precedence violation, or
            an action outside 0..c.
        CellError: for a malformed state vector.
    """
    mask, belt = split_state(product, tls, state)
    if type(action) is not int and not hasattr(action, "__index__"):
        raise ForbiddenTaskError(f"action {action!r}: expected an integer 0..{tls}")
    action = int(action)
    if action == 0:
        return
    if not 1 <= action <= tls:
        raise ForbiddenTaskError(f"action {action}: no such action; expected 0..{tls}")
    part = belt[action - 1]
    if part == 0:
        raise ForbiddenTaskError(f"forbidden Pick&Place of TL {action}: the TL is empty (rule 6)")
    why = mount_violation(product, part, mask)
    if why:
        raise ForbiddenTaskError(f"forbidden Pick&Place of TL {action}: {why}")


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
