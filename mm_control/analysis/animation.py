"""A recorded run as an animation: the joint's side view above the tracking error and the
estimate, with a time cursor (``mm_arm animate BAG``, ``mm_arm run --animate``).

    path = animate(load_run(BAG), "run.gif", fps=30, speed=1.0, start=None, end=None)
    frame_png(load_run(BAG), t=2.0, path="frame.png")

The side view is the scene of ``mm_sim.viz.scene`` seen along -y (the link's plane, x right,
z up): the link and its payload (a steel sphere of the true mass), the spring from its anchor
to the nut (coloured by its force), the nut on its screw and its target (the estimate's
balance point, a ghost), both stops; the link turns red while a supervisor holds the arm. The
geometry is the physics the plant reported in the bag (else the report's). Frames are taken
every ``speed / fps`` s of plant time, each showing the ground-truth sample at or before it.
``.mp4`` needs ffmpeg (matplotlib's FFMpegWriter); without it, and for ``.gif``, Pillow
writes a GIF (an ``.mp4`` asked for then becomes ``.gif``, said on stderr).

analysis: ROS-free (matplotlib Agg).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib import animation
from matplotlib.patches import Circle, Rectangle

from mm_control.analysis.run_signals import Signals, reported_physics, signals
from mm_control.bags.run_data import RunData
from mm_sim.model.params import PlantParams
from mm_sim.viz import scene as sc

DPI = 80
FIGSIZE = (8.0, 7.5)  # in


@dataclass
class _Track:
    """The run's signals the animation shows, one row a ground-truth sample."""

    sig: Signals
    spring_force: np.ndarray
    held: np.ndarray  # bool: a supervisor holds the arm

    @classmethod
    def of(cls, run: RunData) -> _Track:
        sig = signals(run)
        held = np.zeros(len(sig.t), dtype=bool)
        state = run.tracking_state
        if "safety_mode" in state and len(state.ns):
            i = np.searchsorted(state.ns, run.truth.ns, side="right") - 1
            ok = i >= 0
            held[ok] = state["safety_mode"][i[ok]] != 0
        return cls(sig, run.truth["spring_force_on_nut"], held)


class _SideView:
    """The artists of one figure, moved to each frame's sample."""

    def __init__(self, track: _Track, geometry: sc.JointGeometry) -> None:
        self.track, self.g = track, geometry
        g = geometry
        self.fig = fig = plt.figure(figsize=FIGSIZE, dpi=DPI)
        grid = fig.add_gridspec(3, 1, height_ratios=(2.3, 1, 1), hspace=0.35)
        ax = self.ax = fig.add_subplot(grid[0])
        reach = g.link_length + 0.08
        ax.set_xlim(-reach, reach)
        ax.set_ylim(-reach, max(reach, g.nut_max + 0.12))  # (the link hangs down to its stop)
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("z [m]")
        ax.set_title("side view (link plane); the screw stands behind it")
        top = g.nut_max + sc.SCREW_OVERHANG
        ax.add_patch(Rectangle((-0.08, -0.075), 0.16, 0.03, color=sc.DARK[:3]))
        ax.plot([0, 0], [0, top], color=sc.STEEL[:3], lw=3, zorder=1)  # the screw
        ax.add_patch(Rectangle((-0.02, top), 0.04, 0.05, color=sc.DARK[:3]))  # macro motor
        ax.add_patch(Circle((0, 0), 0.0175, color=sc.DARK[:3], zorder=4))  # micro motor
        ray = 0.3 * g.link_length
        for stop in (g.link_min, g.link_max):
            x, _, z = g.on_link(ray, stop)
            ax.plot([0, x], [0, z], color=sc.DARK[:3], lw=1.5, ls="--")
        for a in (g.nut_min - sc.NUT_SIZE[2] / 2, g.nut_max + sc.NUT_SIZE[2] / 2):
            ax.plot([-0.02, 0.02], [a, a], color=sc.DARK[:3], lw=2)
        (self.link,) = ax.plot([], [], lw=7, solid_capstyle="round", zorder=3)
        (self.spring,) = ax.plot([], [], lw=1.5, zorder=2)
        self.payload = Circle((0, 0), 0.01, color=sc.PAYLOAD[:3], zorder=5)
        ax.add_patch(self.payload)
        w, h = sc.NUT_SIZE[0], sc.NUT_SIZE[2]
        self.nut = Rectangle((-w / 2, 0), w, h, color=sc.NUT[:3], zorder=4)
        self.ghost = Rectangle((-w / 2, 0), w, h, color=sc.NUT[:3], alpha=0.3, zorder=4)
        ax.add_patch(self.nut)
        ax.add_patch(self.ghost)
        self.text = ax.text(1.04, 0.97, "", transform=ax.transAxes, va="top", family="monospace")
        sig = track.sig
        err = np.degrees(sig.phi_d - sig.phi)
        ax_e = self.ax_e = fig.add_subplot(grid[1])
        ax_e.plot(sig.t, err, lw=1)
        ax_e.set_ylabel("error [deg]")
        ax_m = self.ax_m = fig.add_subplot(grid[2], sharex=ax_e)
        ax_m.plot(sig.t, sig.m_true, lw=1, label="m (true)")
        ax_m.plot(sig.t, sig.m_hat, lw=1, label="m_hat")
        ax_m.set_ylabel("mass [kg]")
        ax_m.set_xlabel("t [s]")
        ax_m.legend(loc="lower right", fontsize=8)
        self.cursors = [a.axvline(0.0, color="k", lw=0.8) for a in (ax_e, ax_m)]

    def show(self, k: int) -> None:
        """Move every artist to ground-truth sample ``k``."""
        g, tr = self.g, self.track
        sig = tr.sig
        phi, a = float(sig.phi[k]), float(sig.a[k])
        x, _, z = g.on_link(g.link_length, phi)
        self.link.set_data([0, x], [0, z])
        self.link.set_color(sc.LINK_HELD[:3] if tr.held[k] else sc.LINK_OK[:3])
        self.payload.center = (x, z)
        self.payload.set_radius(sc.payload_diameter(float(sig.m_true[k])) / 2)
        coil = np.array(g.spring_coil(phi, a))
        self.spring.set_data(coil[:, 0], coil[:, 2])
        self.spring.set_color(sc.spring_color(float(tr.spring_force[k]), g.max_spring_force)[:3])
        h = sc.NUT_SIZE[2]
        self.nut.set_y(a - h / 2)
        m_hat = float(sig.m_hat[k])
        self.ghost.set_visible(math.isfinite(m_hat))
        if math.isfinite(m_hat):
            self.ghost.set_y(g.balance_point(m_hat) - h / 2)
        state = sc.SceneState(
            0, phi, a, 0.0, float(sig.m_true[k]), float(sig.phi_d[k]), m_hat, bool(tr.held[k])
        )
        self.text.set_text(
            f"t {sig.t[k]:6.3f} s\n" + sc.state_text(state).replace("  m_hat", "\nm_hat")
        )
        for cursor in self.cursors:
            cursor.set_xdata([sig.t[k], sig.t[k]])


def _view(run: RunData) -> _SideView:
    params = reported_physics(run) or PlantParams()
    return _SideView(_Track.of(run), sc.JointGeometry.from_params(params))


def frame_times(
    t: np.ndarray, fps: float, speed: float, start: float | None, end: float | None
) -> np.ndarray:
    """Plant times [s] of the frames: every ``speed / fps`` s from ``start`` to ``end``."""
    if not fps > 0 or not speed > 0:
        raise ValueError(f"fps = {fps} and speed = {speed} must be > 0")
    lo = t[0] if start is None else max(start, t[0])
    hi = t[-1] if end is None else min(end, t[-1])
    if not hi > lo:
        raise ValueError(
            f"no frames between {lo:g} s and {hi:g} s (the run: {t[0]:g}..{t[-1]:g} s)"
        )
    return np.arange(lo, hi + 1e-12, speed / fps)


def animate(
    run: RunData,
    path: str | Path,
    fps: float = 30.0,
    speed: float = 1.0,
    start: float | None = None,
    end: float | None = None,
) -> Path:
    """Write the run's animation to ``path`` (see the module docstring); the path written."""
    path = Path(path)
    if len(run.t) < 2:
        raise ValueError("the run has fewer than two ground-truth samples")
    times = frame_times(run.t, fps, speed, start, end)
    index = np.clip(np.searchsorted(run.t, times + 1e-9, side="right") - 1, 0, len(run.t) - 1)
    if path.suffix == ".mp4" and not animation.writers.is_available("ffmpeg"):
        print(f"no ffmpeg here: writing {path.with_suffix('.gif')} instead", file=sys.stderr)
        path = path.with_suffix(".gif")
    writer = (
        animation.FFMpegWriter(fps=fps)
        if path.suffix == ".mp4"
        else animation.PillowWriter(fps=fps)
    )
    view = _view(run)
    path.parent.mkdir(parents=True, exist_ok=True)
    with writer.saving(view.fig, str(path), DPI):
        for k in index:
            view.show(int(k))
            writer.grab_frame()
    plt.close(view.fig)
    return path


def frame_png(run: RunData, t: float, path: str | Path) -> Path:
    """One frame of the animation, at plant time ``t`` [s], as a PNG."""
    path = Path(path)
    view = _view(run)
    k = int(np.clip(np.searchsorted(run.t, t + 1e-9, side="right") - 1, 0, len(run.t) - 1))
    view.show(k)
    path.parent.mkdir(parents=True, exist_ok=True)
    view.fig.savefig(path, dpi=DPI)
    plt.close(view.fig)
    return path


__all__ = ["animate", "frame_png", "frame_times"]
