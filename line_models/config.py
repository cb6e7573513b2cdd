"""The line file (``line.toml``): upstream arrivals, the upstream buffer, the robot's clock.

Every table and key is optional; a missing file is the paper's line (one part uniform in
0..n per belt cycle, 0 being a gap). Unknown keys are refused naming the closest valid
one, and every bad value is one line naming the file, the field and the value::

    [line]
    name = "module line"

    [arrivals]
    process = "uniform"        # "uniform" | "mix" | "poisson" | "trace"
    # mix:     weights = [w_gap, w_1, .., w_n]   one draw per belt cycle (w_gap: no part)
    # poisson: rate_per_s = 0.3, weights = [w_1, .., w_n] (part mix, default uniform)
    # trace:   file = "arrivals.csv"              (columns time_s,part; relative to this file)

    [buffer]
    capacity = 10              # parts between the upstream section and TL 1 (0: none)
    initial = 0                # parts in it at the start (drawn from the part mix)
    on_full = "block"          # "block": the upstream section waits, producing nothing;
                               # "lose": a part that finds the buffer full is lost

    [robot]
    durations = "table"        # "table": the time-aware model's; "planned": planned
                               # from where the robot is (the process model);
                               # "exponential": random, with the table's means

    [report]
    gantt_minutes = 5          # length of the task strip drawn in the plot

Per-cycle processes (``uniform``, ``mix``) deliver one draw at every belt advance and
also fill the initial belt; the time processes (``poisson``, ``trace``) deliver in time
and the line starts with an empty belt. A full buffer blocks the upstream section
(blocking after service: it holds its finished part until there is room, with capacity
0 until the belt takes it, and produces nothing meanwhile, so the next part is made
only after the held one is delivered); with ``on_full = "lose"`` a part that finds the
buffer full is lost and counted instead. An empty buffer leaves TL 1 empty.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sbc.kernel.errors import LineError
from sbc.kernel.ranges import Range, check_name, shown
from sbc.kernel.textfile import check_keys, file_kind, parse_toml, read_text

#: Arrival processes (see the module doc).
PROCESSES = ("uniform", "mix", "poisson", "trace")
#: Where the robot's task durations come from.
DURATIONS = ("table", "planned", "exponential")
#: What a part that finds the buffer full does (see the module doc).
ON_FULL = ("block", "lose")
#: Largest trace read (rows of time_s,part).
MAX_TRACE_ROWS = 2_000_000
#: Largest buffer a line file may ask for.
MAX_CAPACITY = 100_000
#: Longest ``line.name`` (one line of printable characters: it is printed as
#: ``line: NAME`` and drawn in the plot's title).
MAX_NAME = 200

#: The range of every number of a line file and of its trace (``trace.time_s``).
#: Besides: ``arrivals.weights`` one per part (n + 1 for ``mix``, the first for "no
#: part") with a finite sum > 0; ``buffer.initial`` at most ``buffer.capacity``; trace
#: times written as plain decimals (digits, a point, an optional exponent), in
#: non-decreasing order, trace parts 1..n in plain digits; at most MAX_TRACE_ROWS rows.
RANGES: dict[str, Range] = {
    "arrivals.weights": Range(0.0, 1e300),
    # at most one part per millisecond, like the fastest belt (belt.cycle_s >= 1 ms)
    "arrivals.rate_per_s": Range(1e-9, 1000.0, "parts/s"),
    "buffer.capacity": Range(0, MAX_CAPACITY, integer=True),
    "buffer.initial": Range(0, MAX_CAPACITY, integer=True),
    "report.gantt_minutes": Range(0.1, 24 * 60.0, "min"),
    "trace.time_s": Range(0.0, 1e9, "s"),
}

_TABLES = ("line", "arrivals", "buffer", "robot", "report")
_KEYS = {
    "line": ("name",),
    "arrivals": ("process", "weights", "rate_per_s", "file"),
    "buffer": ("capacity", "initial", "on_full"),
    "robot": ("durations",),
    "report": ("gantt_minutes",),
}
#: Arrival keys each process accepts (besides ``process``).
__all__ = ["RANGES", "Arrivals", "LineConfig", "LineError", "load_line", "load_trace",
           "parse_line", "referenced_files"]  # fmt: skip

_PROCESS_KEYS = {
    "uniform": (),
    "mix": ("weights",),
    "poisson": ("rate_per_s", "weights"),
    "trace": ("file",),
}


@dataclass(frozen=True)
class Arrivals:
    """An arrival process.

    Attributes:
        process: ``uniform``, ``mix``, ``poisson`` or ``trace``.
        weights: ``uniform``/``mix``: ``n + 1`` weights of (no part, part 1..n) per belt
            cycle; ``poisson``: ``n`` weights of the part types.
        rate_per_s: ``poisson``: parts per second.
        trace: ``trace``: ``(time_s, part)`` in time order.
        source: The trace file (for messages).
    """

    process: str = "uniform"
    weights: tuple[float, ...] = ()
    rate_per_s: float = 0.0
    trace: tuple[tuple[float, int], ...] = ()
    source: str = ""

    @property
    def per_cycle(self) -> bool:
        """One draw per belt advance (and an initial belt), not arrivals in time."""
        return self.process in ("uniform", "mix")

    def probabilities(self, n_parts: int) -> tuple[float, ...]:
        """Normalised weights (uniform when none were given)."""
        size = n_parts + 1 if self.per_cycle else n_parts
        w = self.weights or (1.0,) * size
        total = float(sum(w))
        return tuple(float(x) / total for x in w)


@dataclass(frozen=True)
class LineConfig:
    """A validated line file.

    Attributes:
        name: Shown in reports.
        arrivals: The upstream arrival process.
        buffer_capacity: Parts the upstream buffer holds (0: direct handover).
        buffer_initial: Parts in the buffer at the start.
        durations: ``table``, ``planned`` or ``exponential``.
        gantt_minutes: Length of the task strip in the plot.
        source: The file (or ``"default line"``).
        on_full: ``block`` (the upstream section waits) or ``lose`` (the part is lost).
    """

    name: str = "line"
    arrivals: Arrivals = field(default_factory=Arrivals)
    buffer_capacity: int = 10
    buffer_initial: int = 0
    durations: str = "table"
    gantt_minutes: float = 5.0
    source: str = "default line"
    on_full: str = "block"

    @property
    def exact_model_applies(self) -> bool:
        """Whether the time-aware model describes this line exactly: the paper's feed
        (uniform per cycle, nothing buffered at the start) and the model's durations."""
        return (
            self.arrivals.process == "uniform"
            and self.buffer_initial == 0
            and self.durations == "table"
        )


def _number(value: Any, where: str, key: str) -> float:
    return RANGES[key].check(value, f"{where}: field '{key}'", LineError)


def load_line(path: str | Path | None, n_parts: int) -> LineConfig:
    """Read a line file (None: the default line) for a product of ``n_parts`` parts.

    Raises:
        LineError: naming the file and the field for anything invalid.
    """
    if path is None:
        return LineConfig()
    text = read_text(path, LineError, "line file")
    return parse_line(parse_toml(text, str(path), LineError, RANGES), str(path), n_parts)


def referenced_files(path: str | Path | None) -> tuple[tuple[str, Path], ...]:
    """The files a line file names (``arrivals.file``, the trace), as ``(label, path)``:
    inputs of a command that reads the line, which no output may replace. Empty for an
    unreadable or malformed file (loading it reports that)."""
    if path is None:
        return ()
    try:
        data = parse_toml(read_text(path, LineError, "line file"), str(path), LineError)
    except LineError:
        return ()
    arrivals = data.get("arrivals")
    ref = arrivals.get("file") if isinstance(arrivals, dict) else None
    if not isinstance(ref, str) or not ref:
        return ()
    return ((f"arrivals.file of {path}", _relative(ref, str(path))),)


def _relative(ref: str, source: str) -> Path:
    path = Path(ref)
    return path if path.is_absolute() else Path(source).parent / path


def parse_line(data: dict[str, Any], source: str, n_parts: int) -> LineConfig:
    """Build a :class:`LineConfig` from parsed TOML (see :func:`load_line`)."""
    kind = file_kind(data)
    if kind not in (None, "line"):
        raise LineError(f"{source}: this is a {kind} file, not a line file")
    check_keys(data, _TABLES, source, LineError)
    tables = {}
    for name in _TABLES:
        tables[name] = check_keys(data.get(name, {}), _KEYS[name], f"{source}: [{name}]", LineError)
    name = tables["line"].get("name", Path(source).stem if source != "default line" else "line")
    check_name(name, f"{source}: field 'line.name'", LineError, MAX_NAME)
    arrivals = _arrivals(tables["arrivals"], source, n_parts)
    buf = tables["buffer"]
    capacity = int(_number(buf.get("capacity", 10), source, "buffer.capacity"))
    initial = int(_number(buf.get("initial", 0), source, "buffer.initial"))
    if initial > capacity:
        raise LineError(
            f"{source}: field 'buffer.initial': {initial} parts do not fit a buffer of {capacity}"
        )
    on_full = buf.get("on_full", "block")
    if on_full not in ON_FULL:
        raise LineError(
            f"{source}: field 'buffer.on_full': expected one of {list(ON_FULL)}, got {on_full!r}"
        )
    if on_full == "lose" and capacity == 0:
        raise LineError(
            f"{source}: field 'buffer.on_full': \"lose\" needs a buffer (capacity >= 1); "
            "without one every part would be lost"
        )
    durations = tables["robot"].get("durations", "table")
    if durations not in DURATIONS:
        raise LineError(
            f"{source}: field 'robot.durations': expected one of {list(DURATIONS)}, got {durations!r}"
        )
    gantt = float(_number(tables["report"].get("gantt_minutes", 5.0), source,
                          "report.gantt_minutes"))  # fmt: skip
    return LineConfig(name, arrivals, capacity, initial, durations, gantt, source, on_full)


def _arrivals(table: dict[str, Any], source: str, n: int) -> Arrivals:
    where = f"{source}: field 'arrivals"
    process = table.get("process", "uniform")
    if process not in PROCESSES:
        raise LineError(f"{where}.process': expected one of {list(PROCESSES)}, got {process!r}")
    for key in table:
        if key != "process" and key not in _PROCESS_KEYS[process]:
            raise LineError(f"{where}.{key}': not used by process {process!r}")
    weights: tuple[float, ...] = ()
    if "weights" in table:
        size = n + 1 if process == "mix" else n
        what = "no part, parts 1..n" if process == "mix" else "parts 1..n"
        raw = table["weights"]
        rng = RANGES["arrivals.weights"]
        if (
            not isinstance(raw, list)
            or len(raw) != size
            or not all(rng.contains(w) for w in raw)
            or not 0 < sum(float(w) for w in raw) < math.inf
        ):
            raise LineError(
                f"{where}.weights': expected {size} numbers {rng.phrase} ({what}) "
                f"with a finite sum > 0, got {shown(raw)}"
            )
        weights = tuple(float(w) for w in raw)
    if process == "mix" and not weights:
        raise LineError(f"{where}.weights': process 'mix' needs its weights")
    if process == "poisson":
        if "rate_per_s" not in table:
            raise LineError(f"{where}.rate_per_s': process 'poisson' needs a rate")
        rate = float(_number(table["rate_per_s"], source, "arrivals.rate_per_s"))
        return Arrivals(process, weights, rate)
    if process == "trace":
        if "file" not in table or not isinstance(table["file"], str) or not table["file"]:
            raise LineError(f"{where}.file': process 'trace' needs a CSV file name")
        check_name(table["file"], f"{where}.file'", LineError, 4096)
        path = _relative(table["file"], source)
        return Arrivals(process, (), 0.0, load_trace(path, n), str(path))
    return Arrivals(process, weights)


#: A trace time: plain decimal digits with an optional point and exponent (no sign, no
#: ``_``, no ``inf``/``nan``); a part: plain digits.
_DECIMAL = re.compile(r"(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]{1,3})?")
_PART = re.compile(r"[0-9]{1,6}")


def load_trace(path: str | Path, n_parts: int) -> tuple[tuple[float, int], ...]:
    """Read an arrival trace: a CSV with the header ``time_s,part`` and one arrival per
    row, times in seconds from the start (non-decreasing), parts 1..n.

    Raises:
        LineError: naming the file and the line for anything invalid.
    """
    text = read_text(path, LineError, "arrival trace")
    lines = text.splitlines()
    if not lines or [h.strip() for h in lines[0].split(",")] != ["time_s", "part"]:
        raise LineError(f"{path}:1: expected the header 'time_s,part'")
    rows: list[tuple[float, int]] = []
    last = 0.0
    times = RANGES["trace.time_s"]
    for i, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        cells = [c.strip() for c in line.split(",")]
        if len(cells) != 2:
            raise LineError(f"{path}:{i}: expected 'time_s,part', got {line[:60]!r}")
        if not _DECIMAL.fullmatch(cells[0]):
            raise LineError(
                f"{path}:{i}: field 'time_s': expected a plain decimal number of seconds "
                f"{times.phrase} (digits, a point, an optional exponent), got {cells[0][:30]!r}"
            )
        if not _PART.fullmatch(cells[1]):
            raise LineError(
                f"{path}:{i}: field 'part': expected a part number 1..{n_parts} in plain "
                f"digits, got {cells[1][:30]!r}"
            )
        t, part = float(cells[0]), int(cells[1])
        times.check(t, f"{path}:{i}: field 'time_s'", LineError)
        if t < last:
            raise LineError(
                f"{path}:{i}: time {cells[0]} is before the previous ({last:g}); expected "
                "field 'time_s' in non-decreasing order"
            )
        if not 1 <= part <= n_parts:
            raise LineError(f"{path}:{i}: part {part} is not a part 1..{n_parts}")
        rows.append((t, part))
        last = t
        if len(rows) > MAX_TRACE_ROWS:
            raise LineError(f"{path}: more than {MAX_TRACE_ROWS:,} arrivals")
    if not rows:
        raise LineError(f"{path}: the trace holds no arrivals")
    return tuple(rows)
