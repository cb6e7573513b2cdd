"""Product families for any number of parts n: pure, reproducible functions of n.

The complexity study (``sbc study complexity``) needs products of every size, built the
same way each time, so that state counts and learning times can be plotted against n.
Every family is a pure function ``n -> Product`` (no randomness, no files), validated by
the same parser as a product TOML file. Three families:

``module``
    The paper's 8-part module pattern scaled to n. Part 1 is the base plate (first),
    then a chain of parts each after the previous one, a cover after the chain's end,
    two pins after the cover, one free part (only after the base) and the lid n last.
    Numbering as in the module: ``1`` base, ``2 .. L+1`` chain, then the pins, the free
    part, the cover ``n - 1`` and the lid ``n``. Only the chain grows with n (length
    ``L = n - 6``), so for n = 8 this *is* the default product (same rules, same order):
    16 feasible assembly states, 144 states for one TL. For n < 6 the roles are dropped
    in the order chain, free part, second pin, first pin. Feasible assembly states:
    ``F = 2n`` for n >= 6 (and 4, 5, 7 for n = 3, 4, 5).
``chain``
    A strict sequence ``1 -> 2 -> ... -> n``: the most constrained product, ``F = n + 1``.
``loose``
    Base first, lid last, everything else free: ``F = 2^(n-2) + 2`` — the state space
    grows exponentially in n, as without rules (the paper's ``2^n (n+1) - n``).

``F`` counts the empty and the complete assembly; a product has ``F * (n+1)^c`` states
for c TLs (:func:`learning.counting.count_states`) and one of c agents sees
``F * (n+1)``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from sbc.kernel.errors import ConfigError
from sbc.kernel.product import MAX_PARTS, Product, parse_product

#: Smallest n of every family (base, one middle part, lid).
MIN_PARTS = 3


@dataclass(frozen=True)
class Family:
    """One product family.

    Attributes:
        name: Family name (the key in :data:`FAMILIES`).
        description: One line for tables and ``--help``.
        rules: ``n -> (rule strings, part names)``.
        feasible: ``n -> F``, the closed form of the number of feasible assembly states
            (checked against a search of the reachable states in the tests).
    """

    name: str
    description: str
    rules: Callable[[int], tuple[list[str], list[str]]]
    feasible: Callable[[int], int]


def _module_roles(n: int) -> tuple[int, int, int]:
    """Chain length, pins and free parts of the scaled module (see module doc)."""
    middle = n - 2  # between base and lid; one of them is the cover
    pins = min(2, middle - 1)
    free = 1 if middle >= 4 else 0
    chain = middle - 1 - pins - free
    return chain, pins, free


def _module_rules(n: int) -> tuple[list[str], list[str]]:
    chain, pins, free = _module_roles(n)
    cover = n - 1
    chain_parts = list(range(2, 2 + chain))
    pin_parts = list(range(2 + chain, 2 + chain + pins))
    free_parts = list(range(2 + chain + pins, 2 + chain + pins + free))
    # Same rule order as sbc/kernel/data/module8.toml, so that n = 8 gives the identical product.
    rules = ["1 first"]
    prev = 1
    for p in chain_parts:
        rules.append(f"{p} after {prev}")
        prev = p
    rules.append(f"{cover} after {prev}")
    rules += [f"{p} after {cover}" for p in pin_parts]
    rules += [f"{p} after 1" for p in free_parts]
    rules.append(f"{n} after all")
    names = ["part"] * (n + 1)
    names[1] = "base plate"
    for i, p in enumerate(chain_parts, 1):
        names[p] = f"chain part {i}"
    for p, tag in zip(pin_parts, "AB", strict=False):
        names[p] = f"pin {tag}"
    for p in free_parts:
        names[p] = "free part"
    names[cover] = "cover"
    names[n] = "lid"
    return rules, names[1:]


def _module_feasible(n: int) -> int:
    chain, pins, free = _module_roles(n)
    # Middle ideals: a prefix of the chain without the cover (chain + 1 ways), or the
    # whole chain, the cover and any subset of the pins (2^pins); times 2^free.
    middle = (chain + 1 + 2**pins) * 2**free
    return middle + 2  # + the empty assembly and the complete one (lid mounted)


def _chain_rules(n: int) -> tuple[list[str], list[str]]:
    return [f"{p} after {p - 1}" for p in range(2, n + 1)], [f"step {p}" for p in range(1, n + 1)]


def _loose_rules(n: int) -> tuple[list[str], list[str]]:
    names = ["base plate"] + [f"part {p}" for p in range(2, n)] + ["lid"]
    return ["1 first", f"{n} after all"], names


FAMILIES: dict[str, Family] = {
    "module": Family(
        "module",
        "the paper's module scaled to n: base, chain, cover, 2 pins, 1 free part, lid",
        _module_rules,
        _module_feasible,
    ),
    "chain": Family("chain", "strict sequence 1 -> 2 -> ... -> n", _chain_rules, lambda n: n + 1),
    "loose": Family(
        "loose", "base first, lid last, the rest free", _loose_rules, lambda n: 2 ** (n - 2) + 2
    ),
}


def family(name: str) -> Family:
    """The family called ``name``.

    Raises:
        ConfigError: for an unknown name.
    """
    try:
        return FAMILIES[name]
    except KeyError:
        known = ", ".join(FAMILIES)
        raise ConfigError(f"product family: unknown name {name!r} (known: {known})") from None


def make_family(name: str, n: int) -> Product:
    """The product with ``n`` parts of family ``name`` (a pure function of its arguments).

    Args:
        name: A key of :data:`FAMILIES`.
        n: Number of parts, ``MIN_PARTS <= n <= MAX_PARTS``.

    Raises:
        ConfigError: for an unknown family or an n out of range.
    """
    fam = family(name)
    if type(n) is not int or not MIN_PARTS <= n <= MAX_PARTS:
        raise ConfigError(f"parts: expected an integer in {MIN_PARTS}..{MAX_PARTS}, got {n!r}")
    rules, names = fam.rules(n)
    data = {
        "product": {"name": f"{name}-{n}", "rules": rules, "description": fam.description},
        "parts": [{"number": i, "name": nm} for i, nm in enumerate(names, 1)],
    }
    return parse_product(data, f"family {name!r}, n = {n}")[0]


def feasible_count(name: str, n: int) -> int:
    """Closed-form number F of feasible assembly states of ``make_family(name, n)``."""
    return family(name).feasible(n)
