"""Method arguments of the OPC UA model: the types a value may arrive as, the input
arguments of a method (:class:`Arg`), and their check (:func:`parse_arguments`), which
raises :class:`ArgumentError` naming the malformed one. Plain Python (no ``asyncua``);
re-exported by :mod:`interfaces.opcua.model`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from interfaces.opcua.model import Node

#: OPC UA built-in types of the model's values (``ua.VariantType`` names) and the
#: variant types a method argument of that type may arrive as.
INTEGER_TYPES = ("SByte", "Byte", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64")
ACCEPTED_TYPES: dict[str, tuple[str, ...]] = {
    "String": ("String",),
    "Double": ("Double", "Float"),
    "Int32": INTEGER_TYPES,
    "Int64": INTEGER_TYPES,
    "Boolean": ("Boolean",),
}


@dataclass(frozen=True)
class Arg:
    """An input argument of a method.

    Attributes:
        name: Its name (what errors name).
        vtype: Its OPC UA type (a key of :data:`ACCEPTED_TYPES`).
        array: One-dimensional array (True) or scalar.
        doc: Its description (the method's InputArguments property carries it).
        optional: May be left out by a caller that sends only the arguments before it
            (trailing arguments only; an omitted one arrives as ``None``).
    """

    name: str
    vtype: str
    array: bool
    doc: str
    optional: bool = False

    @property
    def signature(self) -> str:
        """``Name: Type`` or ``Name: Type[]`` (in brackets if optional)."""
        text = f"{self.name}: {self.vtype}{'[]' if self.array else ''}"
        return f"[{text}]" if self.optional else text


def parse_arguments(method: Node, variants: Sequence[Any]) -> list[Any]:
    """The Python values of a method call's input arguments, checked against ``method``.

    Variants are duck-typed (``VariantType.name``, ``Value``, ``is_array``,
    ``Dimensions``), so this needs no asyncua. Integers arrive as ``int`` (never bool),
    doubles as ``float``, arrays as lists (a null array as ``[]``).

    Raises:
        ArgumentError: for a wrong argument count, type or array rank, naming it.
    """
    want = method.args
    required = sum(1 for a in want if not a.optional)
    if not required <= len(variants) <= len(want):
        count = f"{required} to {len(want)}" if required < len(want) else str(required)
        raise ArgumentError(
            f"expected {count} argument{'s' if len(want) != 1 else ''} "
            f"({', '.join(a.signature for a in want) or 'none'}), got {len(variants)}",
            index=None,
            code="BadArgumentsMissing" if len(variants) < required else "BadTooManyArguments",
        )
    given = [
        _argument(i, arg, v)
        for i, (arg, v) in enumerate(zip(want[: len(variants)], variants, strict=True))
    ]
    return given + [None] * (len(want) - len(given))


def _argument(index: int, arg: Arg, variant: Any) -> Any:
    vtype = getattr(getattr(variant, "VariantType", None), "name", None)
    value = getattr(variant, "Value", variant)
    is_array = bool(getattr(variant, "is_array", isinstance(value, list)))
    dims = getattr(variant, "Dimensions", None)
    if vtype is None:  # a plain Python value (tests, in-process callers)
        vtype = _python_type(value)
    got = describe_value(vtype, value, is_array)
    if vtype not in ACCEPTED_TYPES[arg.vtype] or is_array != arg.array or (dims and len(dims) > 1):
        raise ArgumentError(
            f"{arg.name}: expected {arg.vtype}{'[]' if arg.array else ''}, got {got}",
            index=index,
            code="BadTypeMismatch",
        )
    if arg.array:
        items = list(value) if value is not None else []
        kind = str if arg.vtype == "String" else float if arg.vtype == "Double" else int
        # A typed numeric array as asyncua decodes it holds only numbers of its type (and
        # trajectories hold thousands: the hot path); strings may be null, plain Python
        # values anything.
        typed = getattr(variant, "VariantType", None) is not None and kind is not str
        for i, item in enumerate(() if typed else items):
            ok = (
                isinstance(item, kind) and not isinstance(item, bool)
                if kind is not float
                else isinstance(item, int | float) and not isinstance(item, bool)
            )
            if not ok:
                raise ArgumentError(
                    f"{arg.name}[{i}]: expected {arg.vtype}, got {item!r:.40}",
                    index=index,
                    code="BadTypeMismatch",
                )
        return [float(x) for x in items] if kind is float else items
    if arg.vtype in ("Int32", "Int64"):
        if not isinstance(value, int) or isinstance(value, bool):
            raise ArgumentError(
                f"{arg.name}: expected {arg.vtype}, got {got}", index=index, code="BadTypeMismatch"
            )
        return int(value)
    if arg.vtype == "Boolean":
        if not isinstance(value, bool):
            raise ArgumentError(
                f"{arg.name}: expected Boolean, got {got}", index=index, code="BadTypeMismatch"
            )
        return value
    if not isinstance(value, str):
        raise ArgumentError(
            f"{arg.name}: expected {arg.vtype}, got {got}", index=index, code="BadTypeMismatch"
        )
    return value


def _python_type(value: Any) -> str:
    item = value[0] if isinstance(value, list) and value else value
    if isinstance(item, bool):
        return "Boolean"
    if isinstance(item, int):
        return "Int64"
    if isinstance(item, float):
        return "Double"
    if isinstance(item, str):
        return "String"
    return type(item).__name__


def describe_value(vtype: str, value: Any, is_array: bool) -> str:
    """``String 'abc'``, ``Double 1.5``, ``String[2]``: a value for a one-line message."""
    if is_array:
        return f"{vtype}[{len(value) if value is not None else 0}]"
    return f"{vtype} {value!r:.40}"


class ArgumentError(ValueError):
    """A method argument (or the argument list) is malformed.

    Attributes:
        index: The argument's position (None: the list as a whole, e.g. its length).
        code: The per-argument status code name (``BadTypeMismatch``,
            ``BadOutOfRange``, ``BadInvalidArgument``, ...); the call itself always
            returns ``BadInvalidArgument``.
    """

    def __init__(
        self, message: str, index: int | None = None, code: str = "BadInvalidArgument"
    ) -> None:
        super().__init__(message)
        self.index = index
        self.code = code
