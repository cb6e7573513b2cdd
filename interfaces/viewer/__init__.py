"""A live 3D view of the cell in the browser, on viser (the extra ``sbc[view]``).

Only the command line imports this package, and only for ``--view`` and ``sbc view``:
viser stays off every other command's import path. What it needs is plain data --
:class:`~sbc.kernel.contracts.CellSpec`, :class:`~sbc.kernel.contracts.RobotSpec`, observations and
plans -- so it sits in the interface layer and serves every backend alike:

- :mod:`interfaces.viewer.picture`: what is shown (robot joints, gripper, every part
  where it is), updated from observations, joint vectors and gripper events; no viser.
- :mod:`interfaces.viewer.player`: plays plans and segments on that picture at a chosen
  speed in a thread of its own, pacing the run that feeds it; no viser.
- :mod:`interfaces.viewer.scene`: the viser scene (robot meshes from the URDF, table,
  belt, station, obstacles, parts, the panel) drawing a picture.
- :mod:`interfaces.viewer.observer`: :class:`~interfaces.viewer.observer.ViewObserver`,
  a :class:`~sbc.kernel.contracts.RunObserver` for ``sbc run --view``, and
  :class:`~interfaces.viewer.observer.ViewedInterface`, a backend wrapper that shows
  what a served backend does (``sbc serve --view``).
"""

from __future__ import annotations

from sbc.kernel.errors import ConfigError

#: Where the viewer serves unless told otherwise (loopback: nobody else can connect).
DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8080


def require_viser() -> None:
    """Fail with one line if the optional extra is missing.

    Raises:
        ConfigError: naming the extra to install.
    """
    try:
        import viser  # noqa: F401
    except ImportError:
        raise ConfigError(
            "--view: the viewer needs the extra 'view' (pip install -e \".[view]\")"
        ) from None
