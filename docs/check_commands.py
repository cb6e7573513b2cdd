"""Run every command the README and the docs show, and compare what they say it prints.

    python docs/check_commands.py [--only WORD] [--list]

Every line of a ```bash block of ``README.md`` and ``docs/*.md`` that starts with ``sbc``
or ``uaread`` (with its ``\\`` continuation lines) is one command, run in a scratch folder
that sees the repository's ``examples/``, in the order the docs give them (a later
command reads what an earlier one wrote). What the docs say it prints is checked:

- ``# key: value`` after a command (``sbc states --tls 1   # states: 144``): the printed
  ``key`` starts with ``value``; ``# [7, 5, 4]``: the output contains it;
- ``#   key: value`` lines under a command (docs/opcua.md): the same, for each line
  (``sim_seconds``, ``wall_seconds`` and ``realtime_factor`` vary from run to run and are
  not compared).

Optional parts are run both ways (``[--shared-q]`` without and with; ``[--line
line.toml]`` with ``examples/line/line.toml``); ``P.toml``/``L.toml`` are the gearbox's
product and the layout written from it; ``sbc serve`` runs in the background until the
commands of its block are done (its password from ``SBC_OPCUA_PASSWORD``). Interactive
commands (``--view``, ``sbc view``: a browser page that runs until Ctrl-C) are listed as
not run; the viewer has its own browser tests. Exit status 1 if any command fails or
prints something else than its doc says.
"""

from __future__ import annotations

import argparse
import os
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
#: Figures that differ from run to run by nature (wall-clock times, their ratios).
VARYING = ("wall_seconds", "sim_seconds", "realtime_factor", "train_seconds")
#: Interactive commands: a page served until Ctrl-C (checked by tests/interfaces' browser tests).
INTERACTIVE = ("--view", "sbc view")
SUBSTITUTE = {" P.toml": " examples/gearbox/product.toml", "[LAYOUT]": ""}
OPTIONAL = {"[--shared-q]": ("", "--shared-q"), "[--line line.toml]": ("", "--line examples/line/line.toml")}  # fmt: skip


def _beside_python(script: str) -> str:
    """A console script of this Python's environment (an unactivated venv has it beside
    the interpreter, not on PATH), else the one on PATH."""
    here = Path(sys.executable).with_name(script)
    return str(here) if here.exists() else shutil.which(script) or script


@dataclass
class Command:
    """One documented command and what its doc says it prints."""

    doc: str
    line: int
    text: str
    expect: list[str] = field(default_factory=list)
    block: int = 0


def commands(path: Path) -> list[Command]:
    """The documented commands of one Markdown file, in order."""
    out: list[Command] = []
    text = path.read_text()
    for number, match in enumerate(re.finditer(r"```bash\n(.*?)```", text, flags=re.S)):
        first = text.count("\n", 0, match.start(1)) + 1
        lines = match[1].splitlines()
        i = 0
        while i < len(lines):
            raw = lines[i].strip()
            start = i
            while raw.endswith("\\") and i + 1 < len(lines):
                i += 1
                raw = raw[:-1].rstrip() + " " + lines[i].strip()
            i += 1
            if raw.startswith("#") and out and out[-1].block == number and raw.startswith("#   "):
                if ": " in raw and not raw[4:].startswith("sbc "):
                    out[-1].expect.append(raw[4:].strip())
                continue
            if not raw.startswith(("sbc ", "uaread ")):
                continue
            command, _, note = raw.partition("#")
            expect = (
                [note.strip()] if re.match(r"\s*(\w+: ([-\d.]+|true|false)\b|\[)", note) else []
            )
            out.append(Command(path.name, first + start, command.strip().rstrip("&").strip(),
                               expect, number))  # fmt: skip
    return out


def variants(cmd: Command) -> list[str]:
    """The command lines to run for one documented command (optional parts both ways)."""
    texts = [cmd.text]
    for part, options in OPTIONAL.items():
        texts = [t.replace(part, o) for t in texts for o in options] if part in cmd.text else texts
    for old, new in SUBSTITUTE.items():
        texts = [t.replace(old, new) for t in texts]
    return [" ".join(t.split()) for t in texts]


def mismatches(expect: list[str], output: str) -> list[str]:
    """The documented lines the output does not show."""
    printed = dict(x.split(": ", 1) for x in output.splitlines() if ": " in x)
    bad = []
    for note in expect:
        key, _, value = note.partition(": ")
        value = value.split("(")[0].split()[0] if value.split() else ""
        if key in VARYING:
            continue
        if note.startswith("["):
            if note.split("#")[0].strip() not in output:
                bad.append(f"{note!r} not in the output")
        elif not printed.get(key, "").startswith(value):
            bad.append(f"{key}: documented {value!r}, printed {printed.get(key)!r}")
    return bad


def _inputs(work: Path, words: list[str]) -> None:
    """Put in place what a command reads and its doc says to bring: the server's
    certificate copied to the client (docs/opcua.md), a control model ``cm.json`` where
    the README only shows how to run one (the one ``sbc learn`` wrote before)."""
    if "--server-cert" in words and (work / "server-pki" / "server-cert.der").exists():
        shutil.copy(
            work / "server-pki" / "server-cert.der", work / words[words.index("--server-cert") + 1]
        )
    if "cm.json" in words and words[1] == "run" and not (work / "cm.json").exists():
        shutil.copy(work / "cm3m.json", work / "cm.json")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", help="run only the commands containing this text")
    ap.add_argument("--list", action="store_true", help="list the commands, run nothing")
    args = ap.parse_args()
    todo = [c for doc in DOCS for c in commands(doc)]
    if args.list:
        for c in todo:
            print(f"{c.doc}:{c.line}: {c.text}  {c.expect or ''}")
        return 0
    work = Path(tempfile.mkdtemp(prefix="sbc-docs-"))
    (work / "examples").symlink_to(ROOT / "examples")
    env = dict(os.environ, MPLBACKEND="Agg", SBC_OPCUA_PASSWORD="docs-check-password")
    exe = {"sbc": [sys.executable, "-m", "sbc.cli"], "uaread": [_beside_python("uaread")]}
    servers: dict[tuple[str, int], subprocess.Popen[str]] = {}
    failed = 0
    print(f"{'doc:line':<18}{'rc':>4}{'s':>7}  command")
    try:
        for cmd in todo:
            if args.only and args.only not in cmd.text:
                continue
            for key in [k for k in servers if k != (cmd.doc, cmd.block)]:
                servers.pop(key).terminate()
            for text in variants(cmd):
                where = f"{cmd.doc}:{cmd.line}"
                if any(i in text for i in INTERACTIVE):
                    print(f"{where:<18}{'-':>4}{'-':>7}  {text}  (interactive: not run)")
                    continue
                words = shlex.split(text)
                _inputs(work, words)
                argv = exe[words[0]] + words[1:]
                if words[:2] == ["sbc", "serve"]:
                    if "--trust-dir" in words:
                        (work / words[words.index("--trust-dir") + 1]).mkdir(exist_ok=True)
                    proc = subprocess.Popen(argv, cwd=work, env=env, text=True,
                                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # fmt: skip
                    servers[(cmd.doc, cmd.block)] = proc
                    assert proc.stderr is not None
                    while "listening on" not in (line := proc.stderr.readline()) and line:
                        pass
                    print(
                        f"{where:<18}{'bg':>4}{'':>7}  {text}  ({'listening' if line else 'DIED'})"
                    )
                    failed += not line
                    continue
                t0 = time.perf_counter()
                done = subprocess.run(argv, cwd=work, env=env, capture_output=True, text=True)
                seconds = time.perf_counter() - t0
                bad = mismatches(cmd.expect, done.stdout)
                if "--security" in words and "client-pki" in text and done.returncode:
                    # the documented first attempt: refused until the client's certificate
                    # is trusted; then "the same command runs"
                    bad += [] if "does not trust this client" in done.stderr else ["no trust hint"]
                    shutil.copy(work / "client-pki" / "client-cert.der", work / "trusted")
                    done = subprocess.run(argv, cwd=work, env=env, capture_output=True, text=True)
                if done.returncode:
                    bad.append(f"exit {done.returncode}: {done.stderr.strip().splitlines()[-1:]}")
                failed += bool(bad)
                print(f"{where:<18}{done.returncode:>4}{seconds:>7.1f}  {text}", flush=True)
                for b in bad:
                    print(f"{'':<29}MISMATCH {b}")
    finally:
        for proc in servers.values():
            proc.terminate()
        shutil.rmtree(work, ignore_errors=True)
    print(f"commands that failed or printed something else: {failed}")
    return int(failed > 0)


if __name__ == "__main__":
    raise SystemExit(main())
