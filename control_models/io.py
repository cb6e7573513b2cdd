"""Control-model files: strict JSON (no NaN/Infinity), versioned, written atomically,
validated on load against the product, the belt and the rules."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from control_models.model import CANCEL, FORMAT, ControlModel, action_names, sequence_from_trace
from control_models.strategy import table_from_actions
from sbc.kernel.atomic import atomic_write_text
from sbc.kernel.errors import ControlModelError, InputError
from sbc.kernel.mdp import CellModel, State, dense_actions, feasible_masks, state_space
from sbc.kernel.product import Product, validate_tls
from sbc.kernel.tasks import task_from_dict
from sbc.kernel.textfile import check_keys, json_safe, parse_json, read_text

#: Largest control-model file read (a 5-TL module's table is about 30 MB).
MAX_FILE_BYTES = 512 * 1024 * 1024

#: Top-level fields of a control-model file.
FIELDS = ("format", "product", "tls", "learner", "actions", "strategy", "sequence", "trace",
          "agents", "metadata")  # fmt: skip


def _entries(table: dict[State, int]) -> list[dict[str, Any]]:
    return [{"state": list(s), "action": a} for s, a in sorted(table.items())]


def to_json_dict(cm: ControlModel) -> dict[str, Any]:
    """The file's JSON document."""
    doc: dict[str, Any] = {
        "format": FORMAT,
        "product": cm.product.to_dict(),
        "tls": cm.tls,
        "learner": json_safe(cm.learner),
        "actions": action_names(cm.tls),
        "strategy": _entries(cm.strategy),
        "sequence": [t.to_dict() for t in cm.sequence],
        "trace": [{"state": list(s), "action": a} for s, a in cm.trace],
    }
    if cm.agent_strategies is not None:
        doc["agents"] = [
            {"agent": i + 1, "strategy": _entries(t)} for i, t in enumerate(cm.agent_strategies)
        ]
    if cm.metadata:
        doc["metadata"] = json_safe(cm.metadata)
    return doc


def control_model_text(cm: ControlModel) -> str:
    """The file's text: strict, compact JSON with a final newline."""
    return json.dumps(to_json_dict(cm), allow_nan=False, separators=(",", ":")) + "\n"


def save_control_model(cm: ControlModel, path: str | Path) -> None:
    """Write ``cm`` to ``path`` atomically as strict JSON."""
    atomic_write_text(path, control_model_text(cm))


def _table(raw: Any, where: str, model: CellModel, agent: bool = False) -> dict[State, int]:
    if not isinstance(raw, list):
        raise ControlModelError(f"{where}: expected a list of {{state, action}} entries")
    n, c = model.n_parts, model.tls
    product = model.product
    masks = set(feasible_masks(product))
    full = (1 << n) - 1
    max_action = 1 if agent else c
    table: dict[State, int] = {}
    for i, e in enumerate(raw):
        w = f"{where}[{i}]"
        if not isinstance(e, dict) or set(e) != {"state", "action"}:
            raise ControlModelError(f"{w}: expected an object with exactly 'state' and 'action'")
        s, a = e["state"], e["action"]
        if not isinstance(s, list) or len(s) != n + c or not all(type(x) is int for x in s):
            raise ControlModelError(
                f"{w}.state: expected {n + c} integers (n = {n} parts, c = {c} TLs)"
            )
        for p in range(n):
            if s[p] not in (0, p + 1):
                raise ControlModelError(f"{w}.state[{p}]: expected 0 or {p + 1}, got {s[p]}")
        for k in range(c):
            if not 0 <= s[n + k] <= n:
                raise ControlModelError(
                    f"{w}.state[{n + k}]: expected a part 0..{n}, got {s[n + k]}"
                )
        state = tuple(s)
        mask = model.mask_of(state)
        if mask not in masks:
            raise ControlModelError(f"{w}.state: assembly {s[:n]} breaks the precedence rules")
        if mask == full:
            raise ControlModelError(f"{w}.state: the target state needs no entry")
        if type(a) is not int or not 0 <= a <= max_action:
            raise ControlModelError(f"{w}.action: expected an integer 0..{max_action}, got {a!r}")
        # The rules of model.forbidden_reason on the state checked above (its message
        # only when they refuse: it checks the state once more, a third of the load).
        if not agent and a and not (s[n + a - 1] and product.can_mount(s[n + a - 1], mask)):
            raise ControlModelError(
                f"{w}.action: {a} is forbidden here ({model.forbidden_reason(state, a)})"
            )
        if state in table:
            raise ControlModelError(f"{w}.state: duplicate entry for {s}")
        table[state] = a
    return table


#: Longest trace of a file: the rollout's cycle cap, plus the final ``cancel``.
MAX_TRACE = 100_001


def _trace(
    raw: Any, where: str, model: CellModel, table: dict[State, int]
) -> list[tuple[State, int | str]]:
    """The rollout of formula (1): consistent states, the strategy's own actions, each
    state following from the previous one, ending with ``cancel`` on the target."""
    if not isinstance(raw, list) or not raw or len(raw) > MAX_TRACE:
        raise ControlModelError(
            f"{where}: expected a non-empty list of at most {MAX_TRACE} {{state, action}}"
        )
    n, c = model.n_parts, model.tls
    trace: list[tuple[State, int | str]] = []
    for i, e in enumerate(raw):
        w = f"{where}[{i}]"
        if not isinstance(e, dict) or set(e) != {"state", "action"}:
            raise ControlModelError(f"{w}: expected an object with exactly 'state' and 'action'")
        s, a = e["state"], e["action"]
        if (
            not isinstance(s, list)
            or len(s) != n + c
            or not all(type(x) is int and 0 <= x <= n for x in s)
        ):
            raise ControlModelError(f"{w}.state: expected {n + c} part numbers 0..{n}")
        state = tuple(s)
        if i == 0 and model.mask_of(state) != 0:
            raise ControlModelError(f"{w}.state: a rollout starts with an empty assembly")
        last = i == len(raw) - 1
        if last:
            if a != CANCEL or not model.is_target(state):
                raise ControlModelError(f"{w}: the trace must end with 'cancel' on the target")
        elif table.get(state) != a:
            raise ControlModelError(f"{w}.action: {a!r} is not the strategy's action here")
        if trace:
            prev, act = trace[-1]
            if model.step(prev, int(act), state[n]).state != state:
                raise ControlModelError(f"{w}.state: does not follow from the previous entry")
        trace.append((state, a))
    return trace


def from_json_dict(doc: Any, source: str = "<control model>") -> ControlModel:
    """Validate a parsed document and build the control model."""
    if not isinstance(doc, dict):
        raise ControlModelError(f"{source}: expected a JSON object")
    if doc.get("format") != FORMAT:
        raise ControlModelError(
            f"{source}: field 'format': expected {FORMAT!r}, got {str(doc.get('format'))[:60]!r}"
        )
    check_keys(doc, FIELDS, source, ControlModelError,
               required=("product", "tls", "actions", "strategy", "sequence", "trace"))  # fmt: skip
    try:
        product = Product.from_dict(doc["product"], f"{source}: product")
        tls = validate_tls(doc["tls"], f"{source}: field 'tls'")
    except InputError as exc:
        raise ControlModelError(str(exc)) from None
    if doc["actions"] != action_names(tls):
        raise ControlModelError(f"{source}: field 'actions': expected {action_names(tls)}")
    model = CellModel(product, tls)
    table = _table(doc["strategy"], f"{source}: field strategy", model)
    space = state_space(product, tls)
    table_from_actions(space, dense_actions(space, table), where=f"{source}: field strategy")
    seq_raw = doc["sequence"]
    if not isinstance(seq_raw, list) or not seq_raw:
        raise ControlModelError(f"{source}: field 'sequence': expected a non-empty list of tasks")
    sequence = tuple(
        task_from_dict(t, f"{source}: field 'sequence[{i}]'") for i, t in enumerate(seq_raw)
    )
    if sequence[-1].kind != "stop":
        raise ControlModelError(f"{source}: field 'sequence': must end with a 'stop' task")
    trace = _trace(doc["trace"], f"{source}: field trace", model, table)
    if sequence != sequence_from_trace(model, trace):
        raise ControlModelError(
            f"{source}: field 'sequence' is not the task sequence of field 'trace' (formula (2))"
        )
    agents = None
    if "agents" in doc:
        raw = doc["agents"]
        if not isinstance(raw, list) or len(raw) != tls:
            raise ControlModelError(
                f"{source}: field 'agents': expected a list of {tls} agents (one per TL)"
            )
        one = CellModel(product, 1)
        agents = []
        for i, ag in enumerate(raw):
            w = f"{source}: field agents[{i}]"
            check_keys(ag, ("agent", "strategy"), w, ControlModelError, required=("strategy",))
            if ag.get("agent", i + 1) != i + 1:
                raise ControlModelError(f"{w}.agent: expected {i + 1}, got {ag.get('agent')!r}")
            agents.append(_table(ag["strategy"], f"{w}.strategy", one, True))
    learner = doc.get("learner", {})
    meta = doc.get("metadata", {})
    if not isinstance(learner, dict) or not isinstance(meta, dict):
        raise ControlModelError(f"{source}: fields 'learner' and 'metadata' must be objects")
    return ControlModel(product, tls, table, sequence, trace, learner, agents, meta)


def load_control_model(path: str | Path) -> ControlModel:
    """Read and validate a control-model file.

    Raises:
        ControlModelError: naming the file and the field for anything invalid.
    """
    p = Path(path)
    _refuse_other_kinds(p)
    text = read_text(p, ControlModelError, "control model", MAX_FILE_BYTES)
    if not text.lstrip().startswith(("{", "[")):
        kind = _kind_of_text(text)
        if kind is not None:
            raise ControlModelError(f"{p}: expected a control model JSON file, got {kind}")
    return from_json_dict(parse_json(text, str(p), ControlModelError), str(p))


#: The first bytes of binary files users may give by mistake, and what they are.
_MAGIC = (
    (b"PK\x03\x04", "a zip archive (a learning checkpoint .npz?)"),
    (b"\x89PNG", "a PNG picture (the learning curve?)"),
    (b"GIF8", "a GIF film (sbc run --record?)"),
    (b"\x93NUMPY", "a NumPy array file"),
)


def _refuse_other_kinds(p: Path) -> None:
    """Name the kind of a binary file given where a control model was expected."""
    try:
        with open(p, "rb") as fh:
            head = fh.read(8)
    except OSError:
        return  # read_text names the problem
    for magic, kind in _MAGIC:
        if head.startswith(magic):
            raise ControlModelError(f"{p}: expected a control model JSON file, got {kind}")


def _kind_of_text(text: str) -> str | None:
    """The kind of SBC input a text that is not JSON is (a product, layout, line or
    robot TOML), or None."""
    from sbc.kernel.textfile import tomllib

    try:
        doc = tomllib.loads(text)
    except ValueError:  # TOMLDecodeError is one
        return None
    kinds = (
        ("parts", "a product TOML (give it as --product; 'sbc learn' writes a control model)"),
        ("belt", "a layout TOML (give it as --layout)"),
        ("station", "a layout TOML (give it as --layout)"),
        ("arrivals", "a line TOML (give it as --line)"),
        ("robot", "a robot TOML or a layout TOML (give it as --robot or --layout)"),
    )
    for key, kind in kinds:
        if key in doc:
            return kind
    return "a TOML file" if doc else None
