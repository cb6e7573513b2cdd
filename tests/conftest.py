"""Shared fixtures: small products and the paper's module."""

from __future__ import annotations

import os
import sys

import pytest

from sbc.kernel.product import Product, default_product, parse_product

# The tests' processes (workers, sbc commands, servers, examples) cache their bytecode as
# Python does by default: an environment that sets PYTHONDONTWRITEBYTECODE (the project's
# development machine does) would recompile SBC's sources in every process a test starts.
os.environ.pop("PYTHONDONTWRITEBYTECODE", None)
sys.dont_write_bytecode = False


def make_product(n: int, rules: list[str], name: str = "test") -> Product:
    """A product with parts 1..n and the given rule strings."""
    data = {
        "product": {"name": name, "rules": rules},
        "parts": [{"number": i, "name": f"p{i}"} for i in range(1, n + 1)],
    }
    return parse_product(data, "<test>")[0]


@pytest.fixture(scope="session")
def module() -> Product:
    return default_product()


@pytest.fixture(scope="session")
def chain3() -> Product:
    """Three parts in a chain 1 -> 2 -> 3."""
    return make_product(3, ["2 after 1", "3 after 2"], "chain3")


@pytest.fixture(scope="session")
def free2() -> Product:
    """Two parts, no rules."""
    return make_product(2, [], "free2")


def pytest_collection_finish(session: pytest.Session) -> None:
    # A first run's kernels, compiled once between the workers (tests/kernel_warmup.py).
    from tests.kernel_warmup import warm_up

    warm_up(len(session.items))
