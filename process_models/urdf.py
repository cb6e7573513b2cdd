"""URDF files of the installed ``example-robot-data`` distribution and their mesh paths.

``example-robot-data`` ships as a cmeel wheel: its robots live under
``cmeel.prefix/share/example-robot-data/robots`` inside site-packages. We locate them
through :mod:`importlib.metadata`; pinocchio reads the URDFs with that ``share``
directory as its package directory, and for pybullet (which knows no package
directories) we write a copy with the ``package://`` mesh URIs resolved.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import os
import re
import tempfile
from pathlib import Path

from sbc.kernel.errors import CellError

DISTRIBUTION = "example-robot-data"
_SHARE = "cmeel.prefix/share"
_MESH_FILENAME = re.compile(r'(<mesh\b[^>]*?\bfilename\s*=\s*")([^"]+)(")')


@functools.lru_cache(maxsize=1)
def share_dir() -> Path:
    """The ``share`` directory of the installed example-robot-data distribution.

    Raises:
        CellError: if the distribution is not installed or has no robots directory.
    """
    try:
        dist = importlib.metadata.distribution(DISTRIBUTION)
    except importlib.metadata.PackageNotFoundError:
        raise CellError(
            f"robot models: the Python distribution {DISTRIBUTION!r} is not installed"
        ) from None
    share = Path(str(dist.locate_file(_SHARE))).resolve()
    if not (share / DISTRIBUTION / "robots").is_dir():
        # Fall back to the file list in case the prefix is laid out differently.
        for f in dist.files or ():
            text = str(f).replace("\\", "/")
            if f"/{DISTRIBUTION}/robots/" in text:
                head = text.split(f"/{DISTRIBUTION}/robots/")[0]
                share = Path(str(dist.locate_file(head))).resolve()
                break
        else:
            raise CellError(f"robot models: no robots directory in distribution {DISTRIBUTION!r}")
    return share


def robots_dir() -> Path:
    """``.../share/example-robot-data/robots`` (holds ``panda_description`` etc.)."""
    return share_dir() / DISTRIBUTION / "robots"


def resolve_uri(uri: str, urdf_dir: Path) -> Path:
    """Absolute path of a mesh reference found in a URDF.

    Args:
        uri: ``package://PKG/rest``, ``file://...``, an absolute or a relative path.
        urdf_dir: Directory of the URDF, for relative paths.

    Returns:
        The absolute path; the first candidate that exists, else the most likely one.
    """
    if uri.startswith("file://"):
        return Path(uri[len("file://") :])
    if not uri.startswith("package://"):
        p = Path(uri)
        return p if p.is_absolute() else (urdf_dir / p).resolve()
    pkg, _, rest = uri[len("package://") :].partition("/")
    # example-robot-data writes package://example-robot-data/robots/...; ROS-style
    # descriptions write package://panda_description/meshes/...; try both layouts.
    candidates = [share_dir() / pkg / rest, robots_dir() / pkg / rest]
    parent = urdf_dir
    for _ in range(4):
        if parent.name == pkg:
            candidates.append(parent / rest)
        parent = parent.parent
    for cand in candidates:
        if cand.exists():
            return cand
    return candidates[0]


def resolved_urdf_text(urdf_path: Path) -> str:
    """The URDF text with every mesh filename replaced by an absolute path.

    Raises:
        CellError: if the URDF cannot be read or a referenced mesh does not exist.
    """
    try:
        text = urdf_path.read_text(encoding="utf-8")
    except OSError as exc:
        raise CellError(f"{urdf_path}: cannot read URDF ({exc.strerror})") from None

    def repl(m: re.Match[str]) -> str:
        path = resolve_uri(m.group(2), urdf_path.parent)
        if not path.exists():
            raise CellError(f"{urdf_path}: mesh {m.group(2)!r} not found (looked at {path})")
        return f"{m.group(1)}{path.as_posix()}{m.group(3)}"

    return _MESH_FILENAME.sub(repl, text)


def default_cache_dir() -> Path:
    """``$SBC_CACHE_DIR``, else ``$XDG_CACHE_HOME/sbc`` (default ``~/.cache/sbc``)."""
    env = os.environ.get("SBC_CACHE_DIR")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "sbc"


def write_resolved_urdf(urdf_path: Path, cache_dir: Path | None = None) -> Path:
    """Write a copy of ``urdf_path`` with absolute mesh paths and return its path.

    The file name carries a hash of the resolved text, so a changed URDF or a moved
    installation yields a new file; concurrent writers are safe because the copy is
    written to a temporary file and renamed into place.

    Raises:
        CellError: if the URDF or a mesh is missing or the cache is not writable.
    """
    text = resolved_urdf_text(urdf_path)
    digest = hashlib.sha1(text.encode("utf-8")).hexdigest()[:12]
    candidates = [cache_dir] if cache_dir is not None else [default_cache_dir(), None]
    last_error = ""
    for base in candidates:
        # None = the system temp dir: a read-only home must not break simulation.
        root = (Path(base) if base is not None else Path(tempfile.gettempdir()) / "sbc") / "urdf"
        target = root / f"{urdf_path.stem}-{digest}.urdf"
        if target.exists():
            return target
        try:
            root.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=root, prefix=f".{target.name}.", suffix=".tmp")
            try:
                with os.fdopen(fd, "w", encoding="utf-8") as fh:
                    fh.write(text)
                os.replace(tmp, target)
            except BaseException:
                Path(tmp).unlink(missing_ok=True)
                raise
            return target
        except OSError as exc:
            last_error = f"{root}: {exc.strerror}"
    raise CellError(f"{urdf_path}: cannot write resolved URDF copy ({last_error})")
