"""A MarkerArray rendered to a PNG (matplotlib 3-D): what a viewer would show of one scene.

    scene_png(marker_array, "scene.png")     # a decoded visualization_msgs/MarkerArray

For a screenshot where no viewer runs (the WebSocket test's client renders what it received).
Reads the markers' fields by name (rclpy or rosbags message objects alike): a cylinder is
drawn as a thick segment along its z axis, a cube as a box, a sphere as a dot of its size, line
strips and lists as lines, text as text; colours as sent. ROS-free.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from mm_msgs_py import marker_cdr as mk


def _axis_z(q: Any) -> np.ndarray:
    """The marker's local z axis in the frame (the third column of its rotation)."""
    x, y, z, w = q.x, q.y, q.z, q.w
    return np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])


def scene_png(array: Any, path: str | Path, title: str = "") -> Path:
    """Render ``array`` (a MarkerArray) to ``path``; the path."""
    fig = plt.figure(figsize=(6.4, 6.4), dpi=90)
    ax = fig.add_subplot(projection="3d")
    for m in array.markers:
        c = (m.color.r, m.color.g, m.color.b)
        alpha = max(float(m.color.a), 0.05)
        p = np.array([m.pose.position.x, m.pose.position.y, m.pose.position.z])
        if m.type == mk.CYLINDER:
            half = _axis_z(m.pose.orientation) * m.scale.z / 2
            ends = np.array([p - half, p + half])
            ax.plot(*ends.T, color=c, alpha=alpha, lw=max(2.0, 250 * m.scale.x))
        elif m.type == mk.CUBE:  # (the scene's boxes are axis-aligned)
            size = np.array([m.scale.x, m.scale.y, m.scale.z])
            ax.bar3d(*(p - size / 2), *size, color=c, alpha=alpha, shade=True)
        elif m.type == mk.SPHERE:
            size = (330 * m.scale.x) ** 2  # (points^2: ~330 pt a metre at these limits)
            ax.scatter(*p, color=c, alpha=alpha, s=size, depthshade=False)
        elif m.type in (mk.LINE_STRIP, mk.LINE_LIST):
            pts = np.array([[q.x, q.y, q.z] for q in m.points])
            if m.type == mk.LINE_STRIP:
                ax.plot(*pts.T, color=c, alpha=alpha, lw=1.5)
            else:
                for a, b in zip(pts[::2], pts[1::2], strict=False):
                    ax.plot(*np.array([a, b]).T, color=c, alpha=alpha, lw=1.5)
        elif m.type == mk.TEXT_VIEW_FACING:
            ax.text(*p, m.text, fontsize=8, ha="center")
    ax.set_xlim(-0.45, 0.45)
    ax.set_ylim(-0.45, 0.45)
    ax.set_zlim(-0.45, 0.6)  # (the link hangs down to its stop)
    ax.set_box_aspect((0.9, 0.9, 1.05))  # (the limits: one scale on every axis)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.view_init(elev=15, azim=-60)
    if title:
        ax.set_title(title)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


__all__ = ["scene_png"]
