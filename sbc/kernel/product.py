"""Products and cells as data: parts, precedence rules, transfer locations.

A product file is TOML::

    [product]
    name = "module-8"
    rules = ["1 first", "2 after 1", "4 after 7", "8 after all"]

    [[parts]]
    number = 1
    name = "base plate"

    [cell]
    tls = 3          # optional; the CLI's --tls overrides it

Rule forms: ``"A after B"`` (part A may be mounted only once B is mounted), ``"A first"``
(every other part after A) and ``"A after all"`` (A after every other part). Parts are
numbered 1..n without gaps, because the state vector stores part p at position p.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from sbc.kernel.errors import CellError, ProductError
from sbc.kernel.ranges import Range, check_name
from sbc.kernel.textfile import check_keys, file_kind, parse_toml, read_text

#: Upper bounds that keep state keys inside one 64-bit integer (n bits + c * 5 bits).
MAX_PARTS = 24
MAX_TLS = 8

#: Longest product, part or description text (names go into plots and files).
MAX_NAME = 200
MAX_DESCRIPTION = 2000
MAX_RULES = 1000

#: The numbers of a product file (names: one line of 1..MAX_NAME printable characters;
#: at most MAX_RULES rules).
RANGES = {
    "parts.number": Range(1, MAX_PARTS, integer=True),
    "cell.tls": Range(1, MAX_TLS, integer=True),
}

_RULE_AFTER = re.compile(r"^\s*(\d{1,3})\s+after\s+(\d{1,3}|all)\s*$")
_RULE_FIRST = re.compile(r"^\s*(\d{1,3})\s+first\s*$")


@dataclass(frozen=True)
class Part:
    """One part of a product.

    Attributes:
        number: Part number, 1..n; also its index in the state vector.
        name: Human-readable name.
    """

    number: int
    name: str


@dataclass(frozen=True)
class Product:
    """A product: its parts and the precedence relation of their assembly.

    Attributes:
        name: Product name.
        parts: Parts ordered by number 1..n.
        precedence: Pairs ``(later, earlier)``: ``later`` may only be mounted after
            ``earlier``. Direct rules as written, expanded from ``first``/``after all``.
        rules: The rule strings as written in the file.
        description: Free text.
    """

    name: str
    parts: tuple[Part, ...]
    precedence: tuple[tuple[int, int], ...]
    # Presentation only: two products with the same parts and precedence are equal,
    # however their rules were written.
    rules: tuple[str, ...] = field(default=(), compare=False)
    description: str = field(default="", compare=False)
    _prereq: tuple[int, ...] = field(default=(), repr=False, compare=False)

    def __post_init__(self) -> None:
        n = len(self.parts)
        masks = [0] * n
        for later, earlier in self.precedence:
            masks[later - 1] |= 1 << (earlier - 1)
        object.__setattr__(self, "_prereq", _transitive(tuple(masks)))

    @property
    def n_parts(self) -> int:
        """Number of parts n."""
        return len(self.parts)

    @property
    def prerequisite_masks(self) -> tuple[int, ...]:
        """Bit mask of every part (transitively) required before part p, index p - 1."""
        return self._prereq

    @property
    def full_mask(self) -> int:
        """Bit mask of the completed assembly."""
        return (1 << self.n_parts) - 1

    def part_name(self, number: int) -> str:
        """Name of part ``number``."""
        return self.parts[number - 1].name

    def mask_of(self, state: Sequence[int]) -> int:
        """Bit mask (bit p - 1 for part p) of the parts a state vector shows mounted."""
        mask = 0
        for p in range(self.n_parts):
            if state[p]:
                mask |= 1 << p
        return mask

    def can_mount(self, part: int, mounted_mask: int) -> bool:
        """Whether ``part`` may be mounted on an assembly holding ``mounted_mask`` (rules 1-5)."""
        if not 1 <= part <= self.n_parts:
            return False
        bit = 1 << (part - 1)
        if mounted_mask & bit:
            return False
        need = self._prereq[part - 1]
        return (mounted_mask & need) == need

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description (used in control-model files)."""
        return {
            "name": self.name,
            "parts": [{"number": p.number, "name": p.name} for p in self.parts],
            "precedence": [[a, b] for a, b in self.precedence],
        }

    @staticmethod
    def from_dict(data: Any, source: str = "<dict>") -> Product:
        """Inverse of :meth:`to_dict`, validated like a TOML file."""
        if not isinstance(data, dict):
            raise ProductError(f"{source}: field 'product' must be an object")
        prec = data.get("precedence", [])
        if not isinstance(prec, list):
            raise ProductError(f"{source}: field 'product.precedence' must be a list of pairs")
        rules = []
        for i, pair in enumerate(prec):
            if (
                not isinstance(pair, list)
                or len(pair) != 2
                or not all(type(x) is int for x in pair)
            ):
                raise ProductError(
                    f"{source}: field 'product.precedence[{i}]' must be a pair [later, earlier] of part numbers"
                )
            rules.append(f"{pair[0]} after {pair[1]}")
        return _build(
            {"name": data.get("name", "product"), "rules": rules},
            data.get("parts"),
            source,
        )


@dataclass(frozen=True)
class Cell:
    """The cell configuration the learner needs.

    Attributes:
        tls: Number of transfer locations c >= 1 on the belt.
    """

    tls: int = 1

    def __post_init__(self) -> None:
        validate_tls(self.tls, "cell.tls")


def validate_tls(tls: Any, where: str = "tls") -> int:
    """Check a number of transfer locations and return it.

    Raises:
        CellError: if it is not an integer in 1..MAX_TLS.
    """
    if type(tls) is not int:
        raise CellError(f"{where}: expected an integer number of transfer locations, got {tls!r}")
    if not 1 <= tls <= MAX_TLS:
        raise CellError(f"{where}: expected 1 <= tls <= {MAX_TLS}, got {tls}")
    return tls


def _transitive(masks: tuple[int, ...]) -> tuple[int, ...]:
    out = list(masks)
    changed = True
    while changed:
        changed = False
        for i, m in enumerate(out):
            acc = m
            bits = m
            while bits:
                j = (bits & -bits).bit_length() - 1
                bits &= bits - 1
                acc |= out[j]
            if acc != m:
                out[i] = acc
                changed = True
    return tuple(out)


def _parse_rule(rule: Any, numbers: set[int], n: int, where: str) -> list[tuple[int, int]]:
    if not isinstance(rule, str) or len(rule) > MAX_NAME:
        shown = repr(rule)[:60]
        raise ProductError(f"{where}: expected a rule string like '7 after 3', got {shown}")
    m = _RULE_AFTER.match(rule)
    if m:
        later = int(m.group(1))
        if m.group(2) == "all":
            pairs = [(later, p) for p in range(1, n + 1) if p != later]
        else:
            pairs = [(later, int(m.group(2)))]
    else:
        m = _RULE_FIRST.match(rule)
        if not m:
            raise ProductError(
                f"{where}: cannot read rule {rule!r}; expected 'A after B', 'A first' or 'A after all'"
            )
        first = int(m.group(1))
        pairs = [(p, first) for p in range(1, n + 1) if p != first]
    for a, b in pairs:
        for x in (a, b):
            if x not in numbers:
                raise ProductError(f"{where}: rule {rule!r} names unknown part {x}")
        if a == b:
            raise ProductError(f"{where}: rule {rule!r} makes part {a} depend on itself")
    return pairs


def _build(meta: dict[str, Any], parts_raw: Any, source: str) -> Product:
    if not isinstance(parts_raw, list) or not parts_raw:
        raise ProductError(f"{source}: field 'parts' must be a non-empty list of [[parts]] tables")
    parts: list[Part] = []
    seen: set[int] = set()
    if len(parts_raw) > MAX_PARTS:
        raise ProductError(
            f"{source}: field 'parts': at most {MAX_PARTS} parts supported, got {len(parts_raw)}"
        )
    for i, entry in enumerate(parts_raw):
        where = f"{source}: field 'parts[{i}]"
        if not isinstance(entry, dict):
            raise ProductError(f"{where}' must be a table with 'number' and 'name'")
        check_keys(entry, ("number", "name"), f"{where}'", ProductError, required=("number",))
        num = entry.get("number")
        if type(num) is not int:
            raise ProductError(f"{where}.number': expected an integer, got {num!r}")
        if num in seen:
            raise ProductError(f"{where}.number': duplicate part number {num}")
        seen.add(num)
        name = check_name(
            entry.get("name", f"part {num}"), f"{where}.name'", ProductError, MAX_NAME
        )
        parts.append(Part(num, name))
    n = len(parts)
    if n > MAX_PARTS:
        raise ProductError(f"{source}: field 'parts': at most {MAX_PARTS} parts supported, got {n}")
    if seen != set(range(1, n + 1)):
        missing = sorted(set(range(1, n + 1)) - seen)
        raise ProductError(
            f"{source}: field 'parts': part numbers must be 1..{n} without gaps (missing {missing})"
        )
    parts.sort(key=lambda p: p.number)
    rules_raw = meta.get("rules", [])
    if not isinstance(rules_raw, list) or len(rules_raw) > MAX_RULES:
        raise ProductError(
            f"{source}: field 'product.rules' must be a list of at most {MAX_RULES} strings"
        )
    pairs: list[tuple[int, int]] = []
    for i, rule in enumerate(rules_raw):
        for pair in _parse_rule(rule, seen, n, f"{source}: field 'product.rules[{i}]'"):
            if pair not in pairs:
                pairs.append(pair)
    cycle = _find_cycle(n, pairs)
    if cycle:
        path = " -> ".join(str(p) for p in cycle)
        raise ProductError(
            f"{source}: field 'product.rules' is cyclic ({path}); no assembly order exists"
        )
    name = check_name(meta.get("name", "product"), f"{source}: field 'product.name'",
                      ProductError, MAX_NAME)  # fmt: skip
    desc = meta.get("description", "")
    if not isinstance(desc, str) or len(desc) > MAX_DESCRIPTION:
        raise ProductError(
            f"{source}: field 'product.description': expected a string of at most "
            f"{MAX_DESCRIPTION} characters"
        )
    return Product(name, tuple(parts), tuple(pairs), tuple(rules_raw), desc)


def _find_cycle(n: int, pairs: list[tuple[int, int]]) -> list[int]:
    """Return a cycle of the 'after' graph as a list of parts, or [] if acyclic."""
    succ: dict[int, list[int]] = {p: [] for p in range(1, n + 1)}
    for later, earlier in pairs:
        succ[earlier].append(later)
    state = dict.fromkeys(succ, 0)
    stack: list[int] = []

    def visit(u: int) -> list[int]:
        state[u] = 1
        stack.append(u)
        for v in succ[u]:
            if state[v] == 1:
                return stack[stack.index(v) :] + [v]
            if state[v] == 0:
                found = visit(v)
                if found:
                    return found
        stack.pop()
        state[u] = 2
        return []

    for p in succ:
        if state[p] == 0:
            found = visit(p)
            if found:
                return found
    return []


def parse_product(data: dict[str, Any], source: str = "<toml>") -> tuple[Product, Cell | None]:
    """Build a product (and the cell, if the document has a ``[cell]`` table) from TOML data.

    Raises:
        ProductError: for unknown keys (naming the closest valid one), a file of another
            kind (a layout, a robot file) or invalid content.
    """
    kind = file_kind(data)
    if kind not in (None, "product"):
        raise ProductError(f"{source}: this is a {kind} file, not a product file")
    check_keys(data, ("product", "parts", "cell"), source, ProductError, required=("parts",))
    meta = data.get("product", {})
    if not isinstance(meta, dict):
        raise ProductError(f"{source}: field 'product' must be a table")
    check_keys(meta, ("name", "description", "rules"), f"{source}: [product]", ProductError)
    product = _build(meta, data.get("parts"), source)
    cell = None
    if "cell" in data:
        raw = data["cell"]
        if not isinstance(raw, dict):
            raise CellError(f"{source}: field 'cell' must be a table")
        check_keys(raw, ("tls",), f"{source}: [cell]", CellError)
        validate_tls(raw.get("tls", 1), f"{source}: field 'cell.tls'")
        cell = Cell(tls=raw.get("tls", 1))
    return product, cell


def load_product(path: str | Path | None = None) -> tuple[Product, Cell | None]:
    """Load a product TOML file; ``None`` loads the default 8-part module.

    Raises:
        ProductError: for a missing file, TOML syntax error or invalid content.
    """
    if path is None:
        text = (
            resources.files("sbc.kernel.data").joinpath("module8.toml").read_text(encoding="utf-8")
        )
        source = "module8.toml (default product)"
    else:
        source = str(path)
        text = read_text(path, ProductError, "product file")
    data = parse_toml(text, source, ProductError, RANGES)
    return parse_product(data, source)


def default_product() -> Product:
    """The paper's 8-part module (reconstructed precedence, see ``sbc/kernel/data/README.md``)."""
    return load_product(None)[0]
