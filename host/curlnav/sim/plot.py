"""Pictures of a run in the paper's style: hard obstacles black, soft magenta, the target green,
the first step's guidance field as a blue quiver, and the trajectory in red (sparse mode) or
orange (dense mode). Also an animated GIF of the same run.

Uses matplotlib's Agg backend: no display needed.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.artist import Artist  # noqa: E402
from matplotlib.collections import LineCollection, PatchCollection  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Circle, Patch, Polygon  # noqa: E402

from curlnav.guidance import field_at  # noqa: E402
from curlnav.sim.runner import RunResult  # noqa: E402

HARD = "black"
SOFT = "magenta"
TARGET = "green"
FIELD = "tab:blue"
HITS = "tab:cyan"
MOVER = "tab:purple"  # moving obstacles: their lanes dashed, the movers filled
MODE_COLOURS = {"sparse": "red", "dense": "darkorange"}


def _extent(result: RunResult) -> tuple[np.ndarray, np.ndarray]:
    """Plot limits: the trajectory, start and target, and the world around them."""
    s = result.scenario
    lo, hi = s.world.bounds()
    keep = [result.poses[:, :2], np.array([s.start, s.target])]
    pts = np.vstack(keep)
    plo, phi = pts.min(axis=0), pts.max(axis=0)
    # A large world (a BARN box) is framed to what the run needs, not the whole map.
    lo, hi = np.minimum(lo, plo), np.maximum(hi, phi)
    span = max(hi - lo)
    margin = 0.06 * span + 0.5
    centre = (lo + hi) / 2
    half = (hi - lo) / 2 + margin
    # Not thinner than 1:2 either way, so a corridor still reads as a picture.
    half = np.maximum(half, 0.5 * half.max())
    return centre - half, centre + half


def _draw_world(ax, result: RunResult) -> None:
    w = result.scenario.world
    patches: list[Patch] = [Circle((x, y), r) for x, y, r in w.circles]
    if w.point_radius > 0:
        patches += [Circle((x, y), w.point_radius) for x, y in w.points]
    patches += [Polygon(p, closed=True) for p in w.polygons]
    if patches:
        ax.add_collection(PatchCollection(patches, facecolor=HARD, edgecolor=HARD, zorder=3))
    if len(w.segments):
        ax.add_collection(LineCollection(list(w.segments.reshape(-1, 2, 2)), colors=HARD, linewidths=2.0, zorder=3))
    if len(w.points) and w.point_radius == 0:
        ax.plot(w.points[:, 0], w.points[:, 1], "o", color=HARD, ms=6, zorder=3)
    if w.has_movers:  # each mover's lane, and the mover where it starts (outlined)
        lanes = w.movers[:, :4].reshape(-1, 2, 2)
        ax.add_collection(LineCollection(list(lanes), colors=MOVER, linewidths=1.0, linestyles="dashed", zorder=2))
        starts = [Circle((x, y), r) for x, y, r in w.movers_at(0.0)]
        ax.add_collection(PatchCollection(starts, facecolor="none", edgecolor=MOVER, lw=1.0, zorder=3))
    soft: list[Patch] = [Circle((x, y), r) for x, y, r in w.soft_circles]
    soft += [Polygon(p, closed=True) for p in w.soft_polygons]
    if soft:
        ax.add_collection(PatchCollection(soft, facecolor=SOFT, edgecolor=SOFT, alpha=0.35, zorder=2))
    if len(w.soft_points):
        # Larger and underneath: a hard obstacle on the same spot shows as a ringed dot.
        ax.plot(w.soft_points[:, 0], w.soft_points[:, 1], "o", color=SOFT, ms=9, zorder=2.5)


def _draw_expectation(ax, result: RunResult) -> None:
    exp = result.scenario.expect
    for poly in exp.never_enter:
        ax.add_patch(Polygon(poly, closed=True, fill=False, hatch="//", edgecolor="0.6", linestyle="--", zorder=1))
    for x, y, r in exp.visits:
        ax.add_patch(Circle((x, y), r, fill=False, edgecolor="0.5", linestyle=":", zorder=1))


def _draw_field(ax, result: RunResult, lo: np.ndarray, hi: np.ndarray, n: int = 30) -> None:
    """The first step's field over the plot, as unit arrows on a square grid: its direction
    is what steers (its size spans decades between the target field and an obstacle's)."""
    if result.first is None:
        return
    step = max(hi - lo) / n
    gx, gy = np.meshgrid(np.arange(lo[0] + step / 2, hi[0], step), np.arange(lo[1] + step / 2, hi[1], step))
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    s = result.scenario
    g = field_at(
        pts,
        np.array(s.target, float),
        result.first_hard,
        result.first_soft,
        result.first.d_hard,
        result.first.d_soft,
        result.config,
    )
    norm = np.hypot(g[:, 0], g[:, 1])
    ok = norm > 0
    safe = np.where(ok, norm, 1.0)
    u = np.where(ok, g[:, 0] / safe, 0.0)
    v = np.where(ok, g[:, 1] / safe, 0.0)
    ax.quiver(
        pts[:, 0],
        pts[:, 1],
        u,
        v,
        color=FIELD,
        alpha=0.5,
        angles="xy",
        scale_units="xy",
        scale=1.0 / (0.75 * step),
        width=0.0022,
        zorder=1,
    )


def _footprint_patch(result: RunResult, pose, **kw) -> Polygon:
    return Polygon(result.scenario.footprint.corners(*pose), closed=True, **kw)


def _path_colours(result: RunResult) -> list[str]:
    """The colour of each step of the path, by the mode it was driven in."""
    return [MODE_COLOURS.get(m, "red") for m in result.modes[: max(len(result.poses) - 1, 0)]]


def _trajectory(result: RunResult) -> LineCollection:
    xy = result.poses[:, :2]
    segs = np.stack([xy[:-1], xy[1:]], axis=1)
    return LineCollection(list(segs), colors=_path_colours(result), linewidths=2.0, zorder=4)


def _legend(ax, result: RunResult) -> None:
    w = result.scenario.world
    handles: list[Artist] = [
        Line2D([], [], marker="o", ls="", color=HARD, label="hard obstacle"),
        Line2D([], [], color="red", lw=2, label="path, sparse mode"),
        Line2D([], [], color=MODE_COLOURS["dense"], lw=2, label="path, dense mode"),
        Line2D([], [], marker="o", ls="", color="0.3", ms=5, label="start"),
        Line2D([], [], marker="*", ls="", color=TARGET, ms=14, label="target"),
        Line2D([], [], marker=r"$\rightarrow$", ls="", color=FIELD, ms=12, label="field at first step"),
    ]
    if len(w.soft_points) or len(w.soft_circles) or w.soft_polygons:
        handles.insert(1, Patch(color=SOFT, label="soft obstacle"))
    if w.has_movers:
        handles.insert(
            1, Line2D([], [], marker="o", ls="--", color=MOVER, label="mover (start: ring, end: disc), lane")
        )
    if result.scenario.sensing == "sensors":
        handles.append(Line2D([], [], marker=".", ls="", color=HITS, label="LIDAR hits"))
    if result.collided:
        handles.append(Line2D([], [], marker="X", ls="", color="crimson", ms=10, label="collision"))
    if result.scenario.expect.never_enter:
        handles.append(Patch(fill=False, hatch="//", edgecolor="0.6", label="must not enter"))
    if len(result.scenario.expect.visits):
        handles.append(Line2D([], [], marker="o", ls="", mfc="none", mec="0.5", ms=12, label="must pass through"))
    ax.legend(
        handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, frameon=False, borderaxespad=0.0
    )


def _setup_axes(result: RunResult, size: float = 7.0):
    """Figure and axes framed on the run, the plot area at most `size` inches either way and
    shaped like the world, with room on the right for the legend."""
    s = result.scenario
    lo, hi = _extent(result)
    aspect = (hi[1] - lo[1]) / (hi[0] - lo[0])
    width = min(size, 0.93 * size / aspect)
    fig, ax = plt.subplots(figsize=(width + 2.9, width * aspect + 1.4), dpi=110)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(True, color="0.9", zorder=0)
    _draw_field(ax, result, lo, hi)
    _draw_expectation(ax, result)
    _draw_world(ax, result)
    ax.plot(*s.target, marker="*", color=TARGET, ms=18, zorder=5)
    tol = Circle(s.target, s.goal_tolerance, fill=False, edgecolor=TARGET, lw=1, zorder=5)
    ax.add_patch(tol)
    ax.plot(*s.start, marker="o", color="0.3", ms=5, zorder=5)
    return fig, ax


def _title(result: RunResult) -> str:
    d = result.summary()
    return (
        f"{result.scenario.name}: {result.scenario.title}\n"
        f"{d['outcome']} after {d['simulated_time_s']:g} s, path {d['path_length_m']:.1f} m "
        f"(straight line {d['straight_line_m']:.1f} m), {d['mode_switches']} mode switches,"
        f" plant {result.plant}"
    )


def plot_trajectory(result: RunResult, path: str | Path) -> Path:
    """Write the run's picture to `path` (PNG)."""
    fig, ax = _setup_axes(result)
    ax.add_collection(_trajectory(result))
    if len(result.first_hard) and result.scenario.sensing == "sensors":
        h = result.first_hard
        ax.plot(h[:, 0], h[:, 1], ".", color=HITS, ms=2, zorder=2, label="first scan")
    ax.add_patch(_footprint_patch(result, result.poses[-1], facecolor="red", edgecolor="k", lw=0.8, zorder=6))
    w = result.scenario.world
    if w.has_movers:  # where the movers are at the run's end
        end = [Circle((x, y), r) for x, y, r in w.movers_at(result.steps * result.scenario.dt)]
        ax.add_collection(PatchCollection(end, facecolor=MOVER, edgecolor=MOVER, zorder=5))
    if result.collision_pose is not None:
        ax.plot(*result.collision_pose[:2], marker="X", color="crimson", ms=14, mec="white", zorder=8)
    _legend(ax, result)
    ax.set_title(_title(result), fontsize=9)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path)
    plt.close(fig)
    return path


def animate_trajectory(result: RunResult, path: str | Path, max_frames: int = 100, fps: int = 10) -> Path:
    """Write an animated GIF of the run: the robot moving, its path growing, its LIDAR hits
    (when the run recorded them). The static picture is drawn once and each frame only
    redraws the moving parts on top of it (blitting), then pillow writes the GIF."""
    from PIL import Image

    fig, ax = _setup_axes(result, size=5.2)
    fig.set_dpi(90)
    _legend(ax, result)
    ax.set_title(_title(result), fontsize=7)
    fig.tight_layout()
    steps = result.steps
    frames = np.unique(np.linspace(0, steps, min(max_frames, steps + 1)).round().astype(int))
    full = _trajectory(result)
    segs, colours = full.get_segments(), _path_colours(result)
    path_line = LineCollection([], linewidths=2.0, zorder=4, animated=True)
    ax.add_collection(path_line)
    robot = _footprint_patch(result, result.poses[0], facecolor="red", edgecolor="k", zorder=6, animated=True)
    ax.add_patch(robot)
    (hits,) = ax.plot([], [], ".", color=HITS, ms=2, zorder=2, animated=True)
    (marker,) = ax.plot([], [], "o", color="red", ms=5, mec="k", zorder=6, animated=True)
    world = result.scenario.world
    movers = [Circle((x, y), r, color=MOVER, zorder=5, animated=True) for x, y, r in world.movers_at(0.0)]
    for c in movers:
        ax.add_patch(c)

    canvas = fig.canvas
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    images: list[Image.Image] = []
    for k in frames:
        canvas.restore_region(background)
        path_line.set_segments(segs[:k])
        path_line.set_color(colours[:k] if k else "red")
        pose = result.poses[k]
        robot.set_xy(result.scenario.footprint.corners(*pose))
        marker.set_data([pose[0]], [pose[1]])
        if result.hits_log:
            h = result.hits_log[min(k, len(result.hits_log) - 1)]
            hits.set_data(h[:, 0], h[:, 1])
        for c, (x, y, _) in zip(movers, world.movers_at(k * result.scenario.dt)):
            c.center = (x, y)
        for artist in (hits, path_line, robot, marker, *movers):
            ax.draw_artist(artist)
        canvas.blit(fig.bbox)
        rgba = np.asarray(canvas.buffer_rgba())
        frame = Image.fromarray(rgba[:, :, :3].copy())
        # One palette for the whole GIF, from the first frame plus the path colours: cheaper
        # than a palette per frame, and the colours do not flicker.
        if not images:
            band = 60
            swatch = Image.new("RGB", (frame.width, frame.height + band), "white")
            swatch.paste(frame)
            keep = ("red", "darkorange", "crimson", HITS)
            w = frame.width // len(keep)
            for i, colour in enumerate(keep):
                rgb = tuple(int(255 * c) for c in matplotlib.colors.to_rgb(colour))
                swatch.paste(rgb, (i * w, frame.height, (i + 1) * w, frame.height + band))
            palette = swatch.quantize(colors=128)
        images.append(frame.quantize(palette=palette, dither=Image.Dither.NONE))
    plt.close(fig)
    path = Path(path)
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0, optimize=False)
    return path
