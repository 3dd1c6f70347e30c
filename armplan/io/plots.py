"""Plots for people: joint profiles against limits, the hand path, tracking, bone frames.

Only this module imports matplotlib (with the non-interactive Agg backend); every function
writes one PNG and returns its path. Figures are deterministic for the same data.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

_DPI = 110

_TITLE_Y = 1.0
"""Title height of a 2-D panel, in axes units (``set_title(y=...)``): where matplotlib puts it
anyway on axes without ticks on top, but given, so that a draw does not measure every tick
label of the axes to find that out (a fifth of a joint figure's draw). 3-D axes keep the
automatic place (their title moves up above the legend)."""


def pyplot():
    import matplotlib  # heavy: matplotlib, only when a plot is drawn

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # heavy: matplotlib

    plt.rcParams.update({"figure.dpi": _DPI, "font.size": 8, "axes.grid": True,
                         "grid.alpha": 0.3, "svg.hashsalt": "armplan",
                         "path.simplify": True})
    return plt


class FigureStock:
    """Figures built before their data (skeletons: the panels, lines, labels that the data do
    not change), by key, for the plot functions to take in place of building them.

    A plot worker fills it while the planner still works (:func:`armplan.io.plotset.prepare`),
    so that a figure's job only fills and draws it; without it the figures are built when
    drawn: the same figures either way (tested). Process-local: a worker forked after it was
    filled has its own copy of each skeleton, and each is taken once."""

    def __init__(self) -> None:
        self._items: dict[tuple, list] = {}

    def put(self, key: tuple, item) -> None:
        self._items.setdefault(key, []).append(item)

    def take(self, key: tuple):
        """A skeleton built for ``key`` (removed from the stock), or None."""
        items = self._items.get(key)
        return items.pop() if items else None

    def keys(self) -> list[tuple]:
        return [k for k, v in self._items.items() if v]


STOCK = FigureStock()
"""This process's skeletons (empty but in a plot worker that prepared some)."""


def build_skeletons(joints: int, frames: int) -> None:
    """Build into :data:`STOCK` the skeletons of an output folder's figures: the joint figure
    of ``joints`` joints with limits (q, qd, qdd and tau are drawn into it), the bone figure of
    ``frames`` frames, the hand path, clearance and tracking figures. A plot worker calls it
    while the planner works."""
    STOCK.put(joint_key(joints, True), joint_skeleton(*joint_key(joints, True)))
    STOCK.put(bones_key(frames), bones_skeleton(*bones_key(frames)))
    for key, make in ((HAND_PATH_KEY, hand_path_skeleton), (CLEARANCE_KEY, clearance_skeleton),
                      (TRACKING_KEY, tracking_skeleton)):
        STOCK.put(key, make(*key))


PLOT_POINTS = 3000
"""Longest line drawn per curve; longer signals are drawn as their min/max envelope per
bucket (every peak kept, so limits are judged on the true extremes)."""


def _envelope(t: np.ndarray, v: np.ndarray, points: int = PLOT_POINTS
              ) -> tuple[np.ndarray, np.ndarray]:
    """(t, v), both (N,), -> at most ~``points`` samples: per bucket of consecutive samples its
    minimum and its maximum, in time order (the tail that fills no bucket as it is)."""
    N = t.shape[0]
    if N <= points:
        return t, v
    k = int(math.ceil(N / (points / 2)))
    nb = N // k
    tb, vb = t[:nb * k].reshape(nb, k), v[:nb * k].reshape(nb, k)
    imin, imax = vb.argmin(axis=1), vb.argmax(axis=1)
    rows = np.arange(nb)
    i0, i1 = np.minimum(imin, imax), np.maximum(imin, imax)
    tt = np.stack([tb[rows, i0], tb[rows, i1]], axis=1).ravel()
    vv = np.stack([vb[rows, i0], vb[rows, i1]], axis=1).ravel()
    return np.concatenate([tt, t[nb * k:]]), np.concatenate([vv, v[nb * k:]])


def _thin(xyz: np.ndarray, points: int = PLOT_POINTS) -> np.ndarray:
    """A curve (N, 3) as every k-th point (ends kept), at most ~``points`` points: for a hand
    path sampled at 1 kHz the points are far closer than a pixel."""
    k = int(math.ceil(xyz.shape[0] / points))
    return xyz if k <= 1 else np.vstack([xyz[::k], xyz[-1:]])


PNG_COMPRESSION = 3
"""zlib level of the PNGs (Pillow's default 6 took 35 of a joint figure's ~250 ms of CPU; 3
takes 21 ms, the files within 10 % of the size; the pixels are the same)."""


def save_figure(fig, path, drawn: bool = False) -> None:
    """Write the matplotlib figure ``fig`` to the PNG ``path`` (zlib level PNG_COMPRESSION);
    every plot of this module is written through it. ``drawn``: the figure's Agg canvas holds
    its pixels already (:class:`_Blit`), written as they are instead of drawn again (the
    same file as ``savefig`` writes for them)."""
    if not drawn:
        fig.savefig(path, pil_kwargs={"compress_level": PNG_COMPRESSION})
        return
    from matplotlib.image import imsave  # heavy: matplotlib (imported by then)

    imsave(path, fig.canvas.buffer_rgba(), format="png", origin="upper", dpi=fig.dpi,
           pil_kwargs={"compress_level": PNG_COMPRESSION})


def _margins(fig, left: float, right: float, bottom: float, top: float, wspace: float = 0.0,
             hspace: float = 0.0) -> None:
    """Fixed figure margins in inches and gaps in inches between panels, instead of
    ``tight_layout`` (which measures every tick label: 0.1-0.4 s of CPU a figure)."""
    w, h = fig.get_size_inches()
    gs = fig.axes[0].get_subplotspec().get_gridspec() if fig.axes else None
    rows, cols = gs.get_geometry() if gs is not None else (1, 1)
    fig.subplots_adjust(left=left / w, right=1 - right / w, bottom=bottom / h, top=1 - top / h,
                        wspace=wspace / (w / cols), hspace=hspace / (h / rows))


def _grid(n: int) -> tuple[int, int]:
    cols = 2 if n <= 8 else 3
    return math.ceil(n / cols), cols


def plot_joint_quantity(path: Path, t: np.ndarray, values: np.ndarray, names: list[str],
                        quantity: str, unit: str, lower: np.ndarray | None,
                        upper: np.ndarray | None) -> Path:
    """One panel per joint of ``values`` (N, n) against t (s), limits dashed in red."""
    return plot_joint_quantities([(path, t, values, names, quantity, unit, lower, upper)])[0]


def _joint_title(name: str, quantity: str, v: np.ndarray, lo: float | None,
                 hi: float | None) -> str:
    if lo is None or hi is None or quantity == "q":
        return name
    peak = max(abs(v).max() / max(abs(lo), abs(hi), 1e-12), 0.0)
    return f"{name}  (peak {100 * peak:.0f} % of limit)"


def plot_joint_quantities(figures: list[tuple]) -> list[Path]:
    """Several :func:`plot_joint_quantity` figures, each given as its argument tuple (path, t,
    values, names, quantity, unit, lower, upper), in order; returns their paths.

    The figures are one figure filled from quantity to quantity (data, limits, titles,
    labels) while the number of joints and whether limits are given stay the same: the same
    pixels as a new figure each (tested), about 30 % less CPU for q, qd, qdd and tau together.
    The first one is taken from :data:`STOCK` when a worker prepared it."""
    plt = pyplot()
    made: list[Path] = []
    fig = sup = key = blit = None
    for path, t, values, names, quantity, unit, lower, upper in figures:
        k = joint_key(values.shape[1], lower is not None and upper is not None)
        if fig is None or k != key:
            if fig is not None:
                plt.close(fig)
            fig, sup = STOCK.take(k) or joint_skeleton(*k)
            key, blit = k, None
        _fill_joints(fig, sup, t, values, names, quantity, unit, lower, upper)
        if len(figures) == 1:
            save_figure(fig, path)
        else:  # the panels' backgrounds and time axes drawn once while their range stays
            blit = blit or _Blit(fig, sup)
            blit.draw()
            save_figure(fig, path, drawn=True)
        made.append(path)
    if fig is not None:
        plt.close(fig)
    return made


class _Blit:
    """Draws a joint figure into its Agg canvas from quantity to quantity, keeping the pixels
    of what the data do not change (the figure and panel backgrounds and the time axes, drawn
    first in every panel) while the time range stays, and drawing the rest over them in the
    order a full draw does (each panel's y axis, lines, frame and title, then the figure's
    title): the same pixels as a full draw (tested), ~0.05 s less CPU per figure."""

    def __init__(self, fig, sup) -> None:
        self.fig, self.sup = fig, sup
        self.axes = [ax for ax in fig.axes if ax.axison]
        self.xlim = None
        self.background = None

    def _dynamic(self) -> list:
        return [self.sup] + [a for ax in self.axes
                             for a in (ax.yaxis, *ax.lines, *ax.spines.values(), ax.title)]

    def draw(self) -> None:
        canvas = self.fig.canvas
        xlim = tuple(self.axes[0].get_xlim())
        if xlim != self.xlim:  # the background for this time range
            dynamic = [a for a in self._dynamic() if a.get_visible()]
            for a in dynamic:
                a.set_visible(False)
            canvas.draw()
            for a in dynamic:
                a.set_visible(True)
            self.background, self.xlim = canvas.copy_from_bbox(self.fig.bbox), xlim
        else:
            canvas.restore_region(self.background)
        for ax in self.axes:
            ax.get_ylim()  # an autoscaled range (q) is brought up to date before it is drawn
            for a in (ax.yaxis, *ax.lines, *ax.spines.values(), ax.title):
                ax.draw_artist(a)
        self.fig.draw_artist(self.sup)


def joint_key(n: int, limited: bool) -> tuple:
    return ("joints", n, limited)


def joint_skeleton(kind: str, n: int, limited: bool):
    """(figure, suptitle) of the joint figure of ``n`` joints without its data: a panel per
    joint (its series, and its lower and upper limit when ``limited``), the time axis below
    each column; :func:`_fill_joints` gives the data, limits, titles and labels. ``kind``:
    "joints" (the :data:`STOCK` key's first item)."""
    plt = pyplot()
    rows, cols = _grid(n)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 1.7 * rows + 0.6), sharex=True,
                             squeeze=False)
    for j in range(rows * cols):
        ax = axes[j // cols][j % cols]
        if j >= n:
            ax.axis("off")
            continue
        ax.plot([], [], lw=1.2, color="C0")
        if limited:
            for _ in range(2):
                ax.axhline(0.0, color="C3", ls="--", lw=0.9)
        if j + cols >= n:  # no panel below: this one carries the time axis
            ax.tick_params(labelbottom=True)
            ax.set_xlabel("t [s]")
        _make_ticks(ax, 8, 8)
    sup = fig.suptitle("", fontsize=10)
    # fixed margins in inches (tight_layout measured every tick label: 1.0 of 1.4 s a figure)
    w, h = fig.get_size_inches()
    fig.subplots_adjust(left=0.75 / w, right=1 - 0.15 / w, bottom=0.45 / h, top=1 - 0.55 / h,
                        wspace=0.75 / (w / cols), hspace=0.5 / (h / rows))
    return fig, sup


def _fill_joints(fig, sup, t, values, names, quantity, unit, lower, upper) -> None:
    """The data of one joint figure into its skeleton (:func:`joint_skeleton`): the series,
    the limits (every quantity but q is shown within 1.15 times its symmetric limit; q's
    range follows its data and limits), the titles and labels."""
    limited = lower is not None and upper is not None
    for j in range(values.shape[1]):
        ax = fig.axes[j]
        v = values[:, j]
        ax.lines[0].set_data(*_envelope(t, v))
        if limited and quantity != "q":
            ax.lines[1].set_ydata([lower[j], lower[j]])
            ax.lines[2].set_ydata([upper[j], upper[j]])
            ax.relim()  # the data limits of the lines as they are now
            ax.autoscale(axis="x")
            span = max(abs(lower[j]), abs(upper[j]))
            ax.set_ylim(-1.15 * span, 1.15 * span)
        else:  # the range follows the data: the limits drawn after them, as axhline does
            for line in ax.lines[1:]:  # (it widens the range only for a limit outside it)
                line.remove()
            ax.relim()
            ax.autoscale()
            if limited:
                for lim in (lower[j], upper[j]):
                    ax.axhline(lim, color="C3", ls="--", lw=0.9)
        ax.set_title(_joint_title(names[j], quantity, v, lower[j], upper[j]) if limited
                     else names[j], fontsize=8, y=_TITLE_Y)
        ax.set_ylabel(f"{quantity} [{unit}]")
    sup.set_text(f"{quantity} against time, limits dashed")


def plot_hand_path(path: Path, hands: dict[str, np.ndarray], waypoints: dict[str, np.ndarray],
                   t: np.ndarray, deviation_m: float, tolerance_m: float) -> Path:
    """3-D hand path(s) with the numbered waypoints, and the hand speed against time.

    hands: tool name -> (N, 3) m along the trajectory; waypoints: tool name -> (K, 3) m;
    deviation_m: the path's max deviation from the commanded segments (m), shown against
    ``tolerance_m``.
    """
    plt = pyplot()
    fig = STOCK.take(HAND_PATH_KEY) or hand_path_skeleton(*HAND_PATH_KEY)
    ax, ax2 = fig.axes
    for k, (name, xyz) in enumerate(sorted(hands.items())):
        line = _thin(xyz)
        ax.plot(line[:, 0], line[:, 1], line[:, 2], lw=1.6, color=f"C{k}", label=name)
        ax.scatter(*xyz[0], s=30, marker="s", color=f"C{k}", depthshade=False)
        w = waypoints.get(name)
        if w is not None and len(w):
            ax.scatter(w[:, 0], w[:, 1], w[:, 2], s=28, color=f"C{k}", edgecolor="k",
                       depthshade=False)
            for i, p in enumerate(w):
                ax.text(p[0], p[1], p[2], f" {i}", fontsize=7)
    ax.set_title(f"hand path (square: start, dots: waypoints)\nmax deviation "
                 f"{1e3 * deviation_m:.3f} mm, tolerance {1e3 * tolerance_m:g} mm", fontsize=9)
    allp = np.concatenate(list(hands.values()))
    mid = (allp.max(0) + allp.min(0)) / 2
    r = max((allp.max(0) - allp.min(0)).max() / 2, 0.05)
    ax.set_xlim(mid[0] - r, mid[0] + r)
    ax.set_ylim(mid[1] - r, mid[1] + r)
    ax.set_zlim(mid[2] - r, mid[2] + r)
    ax.legend(loc="upper left", fontsize=7)
    for k, (name, xyz) in enumerate(sorted(hands.items())):
        speed = np.linalg.norm(np.gradient(xyz, t, axis=0), axis=1)
        ax2.plot(*_envelope(t, speed), color=f"C{k}", lw=1.2, label=name)
    ax2.set_ylim(bottom=0)
    ax2.legend(fontsize=7)
    save_figure(fig, path)
    plt.close(fig)
    return path


HAND_PATH_KEY = ("hand_path",)
"""The :data:`STOCK` key of the hand path figure's skeleton."""


def hand_path_skeleton(kind: str):
    """The hand path figure without its data (:func:`plot_hand_path` draws into it): the 3-D
    panel and the speed panel, their axis labels, the speed panel's title, the tick marks."""
    plt = pyplot()
    fig = plt.figure(figsize=(10, 4.6))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    ax2 = fig.add_subplot(1, 2, 2)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax2.set_xlabel("t [s]")
    ax2.set_ylabel("hand speed [m/s]")
    ax2.set_title("hand speed along the path", y=_TITLE_Y)
    _make_ticks(ax, 9, 10)
    ax.zaxis.get_major_ticks(10)
    _make_ticks(ax2, 8, 9)
    _margins(fig, left=0.25, right=0.2, bottom=0.5, top=0.55, wspace=1.0)
    return fig


def plot_tracking(path: Path, t: np.ndarray, e: np.ndarray, names: list[str],
                  hand_err_mm: dict[str, np.ndarray], tau: np.ndarray, effort: np.ndarray,
                  title: str) -> Path:
    """Joint tracking error (mrad), hand error (mm) and torque as a fraction of its limit."""
    plt = pyplot()
    fig = STOCK.take(TRACKING_KEY) or tracking_skeleton(*TRACKING_KEY)
    axes = fig.axes
    for j, name in enumerate(names):
        axes[0].plot(*_envelope(t, 1e3 * e[:, j]), lw=1, label=name)
    axes[0].legend(fontsize=6, ncol=4)
    for k, (name, err) in enumerate(sorted(hand_err_mm.items())):
        axes[1].plot(*_envelope(t, err), lw=1.2, color=f"C{k}", label=name)
    axes[1].legend(fontsize=7)
    axes[1].set_ylim(bottom=0)
    for j, name in enumerate(names):
        axes[2].plot(*_envelope(t, tau[:, j] / effort[j]), lw=1, label=name)
    for lim in (-1, 1):
        axes[2].axhline(lim, color="C3", ls="--", lw=1)
    axes[2].set_ylim(-1.15, 1.15)
    fig.suptitle(title, fontsize=10)
    save_figure(fig, path)
    plt.close(fig)
    return path


TRACKING_KEY = ("tracking",)
"""The :data:`STOCK` key of the tracking figure's skeleton."""


def tracking_skeleton(kind: str):
    """The tracking figure without its data (:func:`plot_tracking` draws into it): the three
    panels over one time axis, their labels, margins and tick marks."""
    plt = pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(8, 7.5), sharex=True)
    axes[0].set_ylabel("e = q_d - q [mrad]")
    axes[1].set_ylabel("hand error [mm]")
    axes[2].set_ylabel("tau / effort limit")
    axes[2].set_xlabel("t [s]")
    for ax in axes:
        _make_ticks(ax, 11, 10)
    _margins(fig, left=0.75, right=0.15, bottom=0.5, top=0.45, hspace=0.1)
    return fig


def plot_bone_frames(path: Path, bones: np.ndarray, times: np.ndarray,
                     hand_paths: dict[str, np.ndarray] | None = None,
                     outlines: list[dict] | None = None) -> Path:
    """The paper's "bone" view: a sequence of stick figures of the robot over the motion.

    bones: (F, S, 2, 3) line segments (start, end) in m for each frame; times: (F,) s.
    One column per frame: front view (y-z, facing the robot) on top, side view (x-z) below,
    the whole hand path dotted in each panel. ``outlines``: per frame, ``{"front": [...],
    "side": [...], "front_obstacles": [...], "side_obstacles": [...]}`` closed polygons (K, 2)
    in m of the collision shapes (grey) and the obstacles (orange) in each view.
    """
    F = bones.shape[0]
    fig = STOCK.take(bones_key(F)) or bones_skeleton(*bones_key(F))
    axes = np.array(fig.axes).reshape(2, F)
    pts = bones.reshape(-1, 3)
    lo, hi = pts.min(0) - 0.05, pts.max(0) + 0.05
    for f in range(F):
        for row, i in enumerate((1, 0)):
            ax = axes[row][f]
            if hand_paths:
                for xyz in hand_paths.values():
                    line = _thin(xyz)
                    ax.plot(line[:, i], line[:, 2], ":", color="C3", lw=0.8)
            if outlines:
                view = "front" if row == 0 else "side"
                for key, colour in ((view, "0.55"), (f"{view}_obstacles", "C1")):
                    polys = outlines[f].get(key, [])
                    if polys:
                        xy2 = np.concatenate([np.vstack([p, [np.nan, np.nan]]) for p in polys])
                        ax.plot(xy2[:, 0], xy2[:, 1], "-", color=colour, lw=0.6)
            # every segment of the frame as one line, NaN between segments (one artist)
            segs = np.concatenate([bones[f], np.full((bones.shape[1], 1, 3), np.nan)], axis=1)
            xy = segs.reshape(-1, 3)
            ax.plot(xy[:, i], xy[:, 2], "-o", color="C0", lw=2.2, ms=2.5)
            ax.set_xlim(lo[i], hi[i])
            ax.set_ylim(lo[2], hi[2])
            ax.set_aspect("equal")
            if row == 0:
                ax.set_title(f"t = {times[f]:.2f} s", fontsize=8, y=_TITLE_Y)
    fig.suptitle("bone model over the motion (dotted red: hand path"
                 + ("; grey: collision shapes; orange: obstacles)" if outlines else ")"),
                 fontsize=10)
    save_figure(fig, path)
    pyplot().close(fig)
    return path


def _make_ticks(ax, nx: int, ny: int) -> None:
    """Make ``nx`` and ``ny`` major tick marks of ``ax``'s x and y axis now (a draw makes the
    ticks it needs when it first needs them, as these, and draws only the ones it needs)."""
    ax.xaxis.get_major_ticks(nx)
    ax.yaxis.get_major_ticks(ny)


def bones_key(frames: int) -> tuple:
    return ("bones", frames)


def bones_skeleton(kind: str, frames: int):
    """The bone figure of ``frames`` columns without its data (:func:`plot_bone_frames`
    draws into it): the front view above the side view, their axis labels, the margins; the
    tick marks each axis is likely to need are made ahead (a draw makes any more it needs)."""
    plt = pyplot()
    fig, axes = plt.subplots(2, frames, figsize=(1.55 * frames + 0.6, 5.6), sharey=True,
                             squeeze=False)
    for f in range(frames):
        for row, lab in enumerate(("y [m]", "x [m]")):
            ax = axes[row][f]
            ax.tick_params(labelsize=6)
            ax.set_xlabel(lab, fontsize=7)
            _make_ticks(ax, 6, 10)
    axes[0][0].set_ylabel("front view\nz [m]", fontsize=8)
    axes[1][0].set_ylabel("side view\nz [m]", fontsize=8)
    _margins(fig, left=0.6, right=0.1, bottom=0.45, top=0.55, wspace=0.12, hspace=0.6)
    return fig


HAND_AXIS_LENGTH = 0.15
"""m: drawn length of each hand axis in :func:`plot_hand_frames`."""


def plot_hand_frames(path: Path, panels: list[dict]) -> Path:
    """The hand frames drawn on the bone model, one 3-D panel per configuration.

    Each panel: ``title``; ``bones`` (S, 2, 3) m segments; ``hands``: side -> ``R`` (3, 3) the
    tool frame, ``p`` (3,) m its origin (the fingertips), ``palm`` (3,) the palm normal (base
    frame). Axes: x red (the thumb side), y green, z blue (the fingers), palm dashed black.
    """
    plt = pyplot()
    z_floor = 0.5  # m: the waist post is cut here
    fig = plt.figure(figsize=(5.2 * len(panels), 5.6))
    for k, pan in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), k + 1, projection="3d")
        bones = np.array(pan["bones"], dtype=float)
        bones[..., 2] = np.maximum(bones[..., 2], z_floor)
        for s in bones:
            ax.plot(s[:, 0], s[:, 1], s[:, 2], "-o", color="0.45", lw=2.4, ms=2.5)
        for side, h in pan["hands"].items():
            R, p = np.asarray(h["R"]), np.asarray(h["p"])
            for col, colour, label in ((0, "C3", "x thumb"), (1, "C2", "y"),
                                       (2, "C0", "z fingers")):
                v = R[:, col] * HAND_AXIS_LENGTH
                ax.quiver(*p, *v, color=colour, lw=2.0, arrow_length_ratio=0.18)
                ax.text(*(p + 1.12 * v), label, color=colour, fontsize=7)
            n = np.asarray(h["palm"]) * HAND_AXIS_LENGTH * 0.8
            ax.plot(*np.stack([p, p + n]).T, "--", color="k", lw=1.8)
            ax.text(*(p + 1.1 * n), "palm", color="k", fontsize=7)
            ax.text(*(p + np.array([0.0, 0.0, -0.07])), f"{side} hand", color="0.3",
                    fontsize=7, ha="center")
        ax.set_xlim(-0.35, 0.65)
        ax.set_ylim(-0.5, 0.5)
        ax.set_zlim(z_floor, 1.55)
        ax.set_box_aspect((1, 1, 1.1))
        ax.set_xlabel("x forward [m]", fontsize=7)
        ax.set_ylabel("y left [m]", fontsize=7)
        ax.set_zlabel("z up [m]", fontsize=7)
        ax.tick_params(labelsize=6)
        ax.view_init(elev=16, azim=-35)
        ax.set_title(pan["title"], fontsize=9)
    fig.suptitle("hand frames (tool frame at the fingertips): x red (thumb side), y green, "
                 "z blue (fingers), dashed: palm normal", fontsize=9)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)
    return Path(path)


def plot_clearance(path: Path, t: np.ndarray, series: dict[str, np.ndarray],
                   margin: float) -> Path:
    """Smallest clearance over time (mm) of each kind of pair (``series``: label -> (N,) m,
    e.g. self and environment) with the margin as a dashed line."""
    plt = pyplot()
    fig = STOCK.take(CLEARANCE_KEY) or clearance_skeleton(*CLEARANCE_KEY)
    ax = fig.axes[0]
    for k, (label, d) in enumerate(series.items()):
        d = np.asarray(d, dtype=float)
        if not np.any(np.isfinite(d)):
            continue
        tt, vv = _envelope(t, 1e3 * d)
        ax.plot(tt, vv, color=f"C{k}", lw=1.2, label=label)
    ax.axhline(1e3 * margin, color="C3", ls="--", lw=1.0, label=f"margin {1e3 * margin:g} mm")
    ax.axhline(0.0, color="0.3", lw=0.6)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)
    return path


CLEARANCE_KEY = ("clearance",)
"""The :data:`STOCK` key of the clearance figure's skeleton."""


def clearance_skeleton(kind: str):
    """The clearance figure without its data (:func:`plot_clearance` draws into it): its
    panel, labels, title and tick marks."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 3.4))
    ax.set_xlabel("t [s]")
    ax.set_ylabel("min clearance [mm]")
    ax.set_title("smallest clearance over the checked pairs (negative: penetration)",
                 fontsize=10, y=_TITLE_Y)
    _make_ticks(ax, 8, 10)
    return fig
