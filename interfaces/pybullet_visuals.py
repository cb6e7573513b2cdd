"""The robot's looks in the PyBullet backend's pictures, loaded only when a picture is
taken. A layer of :class:`~interfaces.pybullet_backend.PyBulletInterface`.

Reading a robot's visual meshes (COLLADA files for the Panda) is most of the time of
``pybullet.loadURDF``: 0.3 s of every reset, against 6 ms without them, and most runs
never render. So the physics robot is loaded without its visual shapes (PyBullet then
draws its collision shapes, which are made invisible here), and the first picture of a
run builds the visual shapes the URDF gives as static bodies without collision shapes,
which follow the robot's links before every picture. They take no part in the physics:
no collision shape, no mass, no pair. The picture is the one PyBullet draws of the
robot loaded with its visuals, pixel for pixel (``tests/interfaces/test_pybullet_visuals.py``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from interfaces._quiet_pybullet import pb
from interfaces.pybullet_state import _quat_from_mat
from sbc.kernel.errors import InterfaceError

#: The physics robot's flags: its visual shapes are left out (see the module's text).
URDF_FLAGS_WITHOUT_VISUALS = pb.URDF_IGNORE_VISUAL_SHAPES
#: GUI mode draws every frame: the robot is loaded with its visuals, as PyBullet does.
URDF_FLAGS_WITH_VISUALS = pb.URDF_ENABLE_CACHED_GRAPHICS_SHAPES


def hide_shapes(cid: int, body: int) -> None:
    """Make every visual shape of ``body`` invisible (TinyRenderer skips alpha 0)."""
    for shape in pb.getVisualShapeData(body, physicsClientId=cid):
        pb.changeVisualShape(body, shape[1], rgbaColor=[1.0, 1.0, 1.0, 0.0], physicsClientId=cid)


@dataclass(frozen=True)
class _Piece:
    link: int  # PyBullet link index (-1: the base)
    body: int  # the static visual-only body that shows it


class RobotVisuals:
    """The visual shapes of ``robot`` (loaded from ``urdf_path`` without them) as static
    bodies that :meth:`follow` puts where the robot's links are.

    Args:
        cid: The physics client.
        robot: The robot's body (loaded with :data:`URDF_FLAGS_WITHOUT_VISUALS`).
        urdf_path: The URDF the robot was loaded from.

    Raises:
        InterfaceError: if the URDF cannot be read or names a link PyBullet did not load.
    """

    def __init__(self, cid: int, robot: int, urdf_path: str) -> None:
        import yourdfpy  # only a run that takes pictures pays for it

        self._cid, self._robot = cid, robot
        try:
            model = yourdfpy.URDF.load(
                urdf_path,
                build_scene_graph=False,
                build_collision_scene_graph=False,
                load_meshes=False,
                load_collision_meshes=False,
            )
        except Exception as exc:  # yourdfpy raises assorted XML/validation errors
            raise InterfaceError(
                f"pybullet: cannot read the visuals of {urdf_path}: {exc}"
            ) from None
        index = {pb.getBodyInfo(robot, physicsClientId=cid)[0].decode(): -1}
        for j in range(pb.getNumJoints(robot, physicsClientId=cid)):
            index[pb.getJointInfo(robot, j, physicsClientId=cid)[12].decode()] = j
        colours = {m.name: m.color for m in model.robot.materials if m.color is not None}
        base = Path(urdf_path).parent
        pieces = []
        for link in model.robot.links:
            if link.name not in index:
                raise InterfaceError(f"pybullet: link {link.name!r} of {urdf_path} was not loaded")
            for visual in link.visuals:
                shape = _shape(visual.geometry, base, urdf_path)
                if shape is None:
                    continue
                origin = np.eye(4) if visual.origin is None else np.asarray(visual.origin)
                quat = list(_quat_from_mat(origin[:3, :3]))
                colour = _colour(visual.material, colours)
                vis = pb.createVisualShape(
                    visualFramePosition=origin[:3, 3].tolist(),
                    visualFrameOrientation=quat,
                    physicsClientId=cid,
                    **shape,
                    **({} if colour is None else {"rgbaColor": colour}),
                )
                if vis < 0:
                    raise InterfaceError(f"pybullet: cannot load a visual of {link.name!r}")
                body = pb.createMultiBody(0.0, -1, vis, physicsClientId=cid)
                pieces.append(_Piece(index[link.name], body))
        self._pieces = tuple(pieces)
        # The base's URDF frame from its inertial frame (what PyBullet's base pose is).
        dyn = pb.getDynamicsInfo(robot, -1, physicsClientId=cid)
        self._base_from_inertial = pb.invertTransform(dyn[3], dyn[4])

    def follow(self) -> None:
        """Put every visual where its link is now."""
        c = self._cid
        for piece in self._pieces:
            if piece.link == -1:
                pos, orn = pb.getBasePositionAndOrientation(self._robot, physicsClientId=c)
                pos, orn = pb.multiplyTransforms(pos, orn, *self._base_from_inertial)
            else:
                state = pb.getLinkState(
                    self._robot, piece.link, computeForwardKinematics=True, physicsClientId=c
                )
                pos, orn = state[4], state[5]  # the link's URDF frame
            pb.resetBasePositionAndOrientation(piece.body, pos, orn, physicsClientId=c)


def _shape(geometry: Any, base: Path, urdf_path: str) -> dict[str, Any] | None:
    if geometry.mesh is not None:
        name = geometry.mesh.filename
        if name.startswith("file://"):
            name = name[len("file://") :]
        path = Path(name) if Path(name).is_absolute() else base / name
        if not path.is_file():
            raise InterfaceError(f"pybullet: visual mesh {name!r} of {urdf_path} not found")
        # URDF: no scale, one factor or three.
        given = geometry.mesh.scale
        scale = np.broadcast_to(np.asarray(1.0 if given is None else given, dtype=float), (3,))
        return {"shapeType": pb.GEOM_MESH, "fileName": str(path), "meshScale": scale.tolist()}
    if geometry.box is not None:
        half = (np.asarray(geometry.box.size, dtype=float) / 2).tolist()
        return {"shapeType": pb.GEOM_BOX, "halfExtents": half}
    if geometry.cylinder is not None:
        return {
            "shapeType": pb.GEOM_CYLINDER,
            "radius": float(geometry.cylinder.radius),
            "length": float(geometry.cylinder.length),
        }
    if geometry.sphere is not None:
        return {"shapeType": pb.GEOM_SPHERE, "radius": float(geometry.sphere.radius)}
    return None


def _colour(material: Any, colours: dict[str, Any]) -> list[float] | None:
    if material is None:
        return None
    colour = material.color if material.color is not None else colours.get(material.name)
    return None if colour is None else [float(x) for x in colour.rgba]
