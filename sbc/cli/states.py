"""``sbc states``: count the environment's states."""

from __future__ import annotations

import argparse
from typing import Any

from learning.counting import count_agent_states, count_states
from sbc.cli._common import add_product_args, product_and_tls

HELP = "count the states of the environment (with or without the assembly rules)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_product_args(p)
    p.add_argument("--no-rules", action="store_true", help="ignore the precedence rules")
    p.add_argument(
        "--per-agent", action="store_true", help="count the states one agent of c agents sees"
    )


def execute(args: argparse.Namespace) -> dict[str, Any]:
    product, tls = product_and_tls(args)
    rules = not args.no_rules
    if args.per_agent:
        return {"states": count_agent_states(product, rules), "tls": tls, "per_agent": True}
    return {"states": count_states(product, tls, rules), "tls": tls, "rules": rules}
