"""The taught points of ``sbc view``: how they are marked, labelled and picked.

A usable point is a small green dot (a cluster of them at the station stays readable);
an unusable one a red sphere of :data:`BAD_RADIUS_M` with its frame's axes. The names
of unusable points that lie close together (16 of them over one TL) share one label,
``16 not usable: TL 2``, with the first names under it, instead of piling up. The
chosen point gets a larger frame. The picker is two lists: the group (each TL, the
station, home) and the points of that group.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from interfaces.viewer.scene import TaughtPointView

#: Radius of a usable point's dot and of an unusable point's sphere [m].
OK_RADIUS_M = 0.004
BAD_RADIUS_M = 0.012
#: Unusable points of one group (a TL, the station) closer than this to another point of
#: their label share it [m]: one label over a TL, not one over its approach points and
#: another just under it at the grasp points.
LABEL_CLUSTER_M = 0.15
#: Names listed under a shared label.
NAMES_PER_LABEL = 3

_TL = re.compile(r"\bTL (\d+)\b")


def point_group(name: str) -> str:
    """The group of a taught point in the picker: ``TL 2``, ``station`` or ``home``
    (anything else: ``other``)."""
    m = _TL.search(name)
    if m is not None:
        return f"TL {m.group(1)}"
    if "station" in name:
        return "station"
    return "home" if "home" in name else "other"


def groups(points: Sequence[TaughtPointView]) -> dict[str, list[str]]:
    """Group name -> its points' names, groups in order of first appearance."""
    out: dict[str, list[str]] = {}
    for pt in points:
        out.setdefault(point_group(pt.name), []).append(pt.name)
    return out


def label_clusters(points: Sequence[TaughtPointView]) -> list[tuple[np.ndarray, str]]:
    """One ``(position, text)`` label per cluster of unusable points (points of one
    :func:`point_group` within :data:`LABEL_CLUSTER_M` of some point of the cluster),
    above its highest point."""
    clusters: list[list[TaughtPointView]] = []
    for pt in (p for p in points if not p.ok):
        xyz = np.asarray(pt.pose)[:3, 3]
        near = [
            cl
            for cl in clusters
            if point_group(cl[0].name) == point_group(pt.name)
            and min(np.linalg.norm(np.asarray(q.pose)[:3, 3] - xyz) for q in cl) <= LABEL_CLUSTER_M
        ]
        # the point may join clusters that were apart until now (single linkage)
        merged = [pt] + [q for cl in near for q in cl]
        clusters = [cl for cl in clusters if not any(cl is n for n in near)] + [merged]
    order = {id(p): i for i, p in enumerate(points)}
    clusters = sorted((sorted(cl, key=lambda p: order[id(p)]) for cl in clusters),
                      key=lambda cl: order[id(cl[0])])  # fmt: skip
    out = []
    for cl in clusters:
        xyz = np.array([np.asarray(p.pose)[:3, 3] for p in cl])
        top = xyz.mean(axis=0)
        top[2] = xyz[:, 2].max() + 0.03
        if len(cl) == 1:
            text = cl[0].name
        else:
            names = [p.name for p in cl[:NAMES_PER_LABEL]]
            more = len(cl) - len(names)
            text = f"{len(cl)} not usable: {point_group(cl[0].name)}\n" + "\n".join(names)
            if more:
                text += f"\n... and {more} more (pick them in the panel)"
        out.append((top, text))
    return out


def mark_taught_points(
    server: Any,
    points: Sequence[TaughtPointView],
    on_select: Callable[[TaughtPointView], None],
    xyz: Callable[[Any], tuple[float, float, float]],
    wxyz: Callable[[np.ndarray], tuple[float, float, float, float]],
) -> None:
    """Draw ``points`` into a viser ``server`` and add the two-level picker.

    Args:
        server: The viser server.
        points: The taught points.
        on_select: Called with the chosen point.
        xyz: A position as viser takes it.
        wxyz: A pose's rotation as viser takes it.
    """
    scene = server.scene
    for i, pt in enumerate(points):
        where = xyz(np.asarray(pt.pose)[:3, 3])
        if pt.ok:
            scene.add_icosphere(f"/taught/{i}", radius=OK_RADIUS_M, color=(40, 170, 60),
                                position=where, cast_shadow=False)  # fmt: skip
        else:
            scene.add_frame(f"/taught/{i}", axes_length=0.04, axes_radius=0.002,
                            origin_radius=BAD_RADIUS_M, origin_color=(220, 30, 30),
                            position=where, wxyz=wxyz(pt.pose))  # fmt: skip
    labels = label_clusters(points)

    def add_labels(target: Any) -> None:
        for k, (pos, text) in enumerate(labels):
            target.add_label(f"/labels/taught/{k}", text, position=xyz(pos),
                             anchor="bottom-right")  # fmt: skip

    add_labels(scene)
    # Sent again to each page that connects (a page loading while the scene is sent
    # could miss the labels, drawn by another renderer than the boxes).
    server.on_client_connect(lambda client: add_labels(getattr(client, "scene", scene)))
    chosen = scene.add_frame("/taught/chosen", axes_length=0.08, axes_radius=0.003,
                             origin_radius=0.006, visible=False)  # fmt: skip
    by_name = {pt.name: pt for pt in points}
    grouped = groups(points)
    first = next(iter(grouped))
    group = server.gui.add_dropdown(
        "group", [f"{g} ({len(n)})" for g, n in grouped.items()], initial_value=None
    )
    point = server.gui.add_dropdown("taught point", grouped[first], initial_value=grouped[first][0])

    def select(name: str) -> None:
        pt = by_name.get(name)
        if pt is None:
            return
        chosen.position, chosen.wxyz = xyz(np.asarray(pt.pose)[:3, 3]), wxyz(pt.pose)
        chosen.visible = True
        on_select(pt)

    @group.on_update
    def _(_: Any) -> None:
        names = grouped[group.value.rsplit(" (", 1)[0]]
        point.options = names
        point.value = names[0]
        select(names[0])

    @point.on_update
    def _(_: Any) -> None:
        select(point.value)
