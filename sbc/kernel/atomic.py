"""Writing files so that nothing is ever half-written or silently clobbered.

- Atomic: a file is written to a temporary sibling, flushed, synced and renamed over its
  name, so a crash or Ctrl-C leaves either the old file or the new one.
- Refused targets: a folder, a character or block device, a FIFO or socket, a symlink
  loop; a symlink is written through (its target is replaced, the link stays).
- :class:`Outputs`: the files of one command, declared before any work. An output that
  is one of the command's inputs, or another of its outputs, is refused (resolved
  paths compared, like Git refusing to clobber; :meth:`Outputs.add_inputs` adds the
  files named inside an input, such as a line file's trace); all outputs are staged to temporary
  files first and renamed only when every one has been written, so a command writes all
  of its outputs or none of them (a full disk leaves no half set behind).

Failures are :class:`sbc.kernel.errors.OutputError` with one line naming the file.
"""

from __future__ import annotations

import contextlib
import os
import stat
import tempfile
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import IO, Any

from sbc.kernel.errors import OutputError


def _resolved(path: Path) -> Path:
    """``path`` with every symlink followed.

    Raises:
        OutputError: for a symlink loop (or a chain too long to follow).
    """
    try:
        return path.resolve(strict=False)
    except (RuntimeError, OSError):  # Python < 3.13: RuntimeError("Symlink loop ...")
        raise OutputError(
            f"{path}: is a symlink loop (or too many levels of symlinks); give a file name"
        ) from None


def _target(path: str | Path) -> Path:
    """The file that writing ``path`` replaces (a symlink's target), checked."""
    raw = Path(path)
    if str(path) == "-":
        raise OutputError("-: standard output is not accepted here; give a file name")
    absolute = raw.absolute()
    if absolute.parts[1:2] in (("dev",), ("proc",)) and absolute.parts[1:3] != ("dev", "shm"):
        # /dev/stdout, /dev/full, /proc/self/fd/1: streams and devices, never files
        raise OutputError(f"{raw}: is a stream or device, not a regular file; give a file name")
    target = _resolved(raw) if raw.is_symlink() else raw
    try:
        st = os.stat(target)
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise OutputError(f"{raw}: cannot write ({exc.strerror})") from None
    if st is not None:
        mode = st.st_mode
        if stat.S_ISDIR(mode):
            raise OutputError(f"{raw}: is a folder; expected a file name")
        if not stat.S_ISREG(mode):
            kind = "a FIFO" if stat.S_ISFIFO(mode) else "a device or socket"
            raise OutputError(f"{raw}: is {kind}, not a regular file; give a file name")
    folder = target.parent if str(target.parent) else Path(".")
    if not folder.is_dir():
        raise OutputError(f"{raw}: cannot write here (folder {folder} does not exist)")
    if not os.access(folder, os.W_OK):
        raise OutputError(f"{raw}: cannot write here (folder {folder} is not writable)")
    return target


def check_writable(path: str | Path) -> Path:
    """Fail early (before long work) if ``path`` cannot be written; returns ``path``.

    Raises:
        OutputError: for a folder, a device, a FIFO, a missing or read-only folder.
    """
    _target(path)
    return Path(path)


def _temporary(target: Path, binary: bool) -> tuple[IO[Any], str]:
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    except OSError as exc:
        raise OutputError(f"{target}: cannot write here ({exc.strerror})") from None
    if binary:
        return os.fdopen(fd, "wb"), tmp
    return os.fdopen(fd, "w", encoding="utf-8"), tmp


def _finish(fh: IO[Any], tmp: str, label: Path) -> None:
    """Flush and sync a staged file and give it the mode a plain open() would."""
    try:
        fh.flush()
        os.fsync(fh.fileno())
        fh.close()
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
    except OSError as exc:
        _close_quietly(fh)
        raise OutputError(f"{label}: cannot write ({exc.strerror})") from None


def _close_quietly(fh: IO) -> None:
    """Close a staged file that failed: flushing its buffer fails again on a full disk,
    and the file is removed anyway."""
    with contextlib.suppress(OSError):
        fh.close()


def _write_error(label: Path, exc: OSError) -> OutputError:
    reason = exc.strerror or " ".join(str(exc).split())[:200] or type(exc).__name__
    return OutputError(f"{label}: cannot write ({reason})")


@contextlib.contextmanager
def atomic_open(path: str | Path, mode: str = "w") -> Iterator[IO[Any]]:
    """Open a temporary sibling of ``path``'s target for writing; rename it over the target
    on success, remove it on any failure.

    Raises:
        OutputError: for a refused target or when writing fails (e.g. the disk is full).
    """
    label = Path(path)
    target = _target(path)
    fh, tmp = _temporary(target, "b" in mode)
    try:
        try:
            yield fh
        except OSError as exc:
            raise _write_error(label, exc) from None
        _finish(fh, tmp, label)
        try:
            os.replace(tmp, target)
        except OSError as exc:
            raise _write_error(label, exc) from None
    except BaseException:
        _close_quietly(fh)
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically."""
    with atomic_open(path, "w") as fh:
        fh.write(text)


def atomic_write_with(
    path: str | Path, writer: Callable[[IO[Any]], object], binary: bool = True
) -> None:
    """Let ``writer`` fill a temporary file, then rename it to ``path``."""
    with atomic_open(path, "wb" if binary else "w") as fh:
        writer(fh)


def make_folder(label: str, path: str | Path) -> Path:
    """An output folder (created with its parents if missing).

    Raises:
        OutputError: naming ``label`` if the path is a file or cannot be created.
    """
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise OutputError(f"{label} {out}: exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{label} {out}: cannot make the folder ({exc.strerror})") from None
    return out


def _real(path: str | Path) -> str:
    """The path with symlinks followed as far as they go (a loop stays as it is)."""
    return os.path.realpath(os.path.abspath(path))


def same_file(a: str | Path, b: str | Path) -> bool:
    """Whether two paths name the same file (resolved, or the same inode; the file need
    not exist; a symlink loop is only the same as itself)."""
    if _real(a) == _real(b):
        return True
    try:
        return os.path.samefile(a, b)  # hard links, bind mounts
    except (OSError, ValueError):
        return False


class Outputs:
    """The output files of one command: declared up front, written all or none.

    Args:
        inputs: ``(label, path)`` of every file the command reads (None entries are
            skipped); no output may be one of them.

    Example::

        outs = Outputs([("--product", args.product)])
        cm_path = outs.add("--out", args.out)
        png_path = outs.add("--curve", args.curve)
        ...  # the long work
        with outs.commit() as stage:
            stage.text(cm_path, json_text)
            stage.write(png_path, lambda fh: fig.savefig(fh, format="png"))
    """

    def __init__(self, inputs: Iterable[tuple[str, str | Path | None]] = ()) -> None:
        self._inputs: list[tuple[str, Path]] = []
        self._outputs: list[tuple[str, Path]] = []
        self.add_inputs(inputs)

    def add_inputs(self, inputs: Iterable[tuple[str, str | Path | None]]) -> None:
        """Declare more inputs (None entries are skipped): files named inside an input
        (a line file's trace, a layout's product file) or found once it is read.

        Raises:
            OutputError: if one of them is an output declared already.
        """
        for label, path in inputs:
            if path is None:
                continue
            p = Path(path)
            for out_label, out in self._outputs:
                if same_file(p, out):
                    raise OutputError(
                        f"{out_label} {out}: is also the input {label} {p}; "
                        "give it another name (nothing was written)"
                    )
            self._inputs.append((label, p))

    def add(self, label: str, path: str | Path) -> Path:
        """Declare an output; returns its path.

        Raises:
            OutputError: if it is an input, another output, a symlink loop, or cannot
                be written.
        """
        p = Path(path)
        for other_label, other in (*self._inputs, *self._outputs):
            if same_file(p, other):
                kind = "input" if (other_label, other) in self._inputs else "output"
                raise OutputError(
                    f"{label} {p}: is also the {kind} {other_label} {other}; "
                    "give it another name (nothing was written)"
                )
        check_writable(p)
        self._outputs.append((label, p))
        return p

    @contextlib.contextmanager
    def commit(self) -> Iterator[Stage]:
        """Stage the files (see :class:`Stage`); rename them all when the block ends
        without an error, else remove every staged file."""
        stage = Stage()
        try:
            yield stage
            stage.publish()
        finally:
            stage.discard()


class Stage:
    """Files written to temporary siblings, renamed together by :meth:`publish`."""

    def __init__(self) -> None:
        self._staged: list[tuple[str, Path, Path]] = []  # (tmp, target, label)

    def write(
        self, path: str | Path, writer: Callable[[IO[Any]], object], binary: bool = True
    ) -> None:
        """Stage ``path``: ``writer`` fills its temporary file."""
        label = Path(path)
        target = _target(path)
        fh, tmp = _temporary(target, binary)
        self._staged.append((tmp, target, label))
        try:
            writer(fh)
        except OSError as exc:
            _close_quietly(fh)
            raise _write_error(label, exc) from None
        except BaseException:
            _close_quietly(fh)
            raise
        _finish(fh, tmp, label)

    def text(self, path: str | Path, text: str) -> None:
        """Stage ``path`` with ``text`` (UTF-8)."""
        self.write(path, lambda fh: fh.write(text), binary=False)

    def publish(self) -> None:
        """Rename every staged file over its target."""
        staged, self._staged = self._staged, []
        for tmp, target, label in staged:
            try:
                os.replace(tmp, target)
            except OSError as exc:
                self._staged = [s for s in staged if os.path.exists(s[0])]
                raise _write_error(label, exc) from None

    def discard(self) -> None:
        """Remove whatever is still staged."""
        for tmp, _, _ in self._staged:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        self._staged = []
