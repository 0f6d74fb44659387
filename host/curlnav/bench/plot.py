"""A picture of one benchmark run: the world's cylinders in black, the goal circle in green,
the robot's path coloured by what the planner was doing, the footprint where it ended (red if
it touched something). For looking at the runs that failed.

Uses matplotlib's Agg backend: no display needed.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection, PatchCollection  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Circle, Polygon  # noqa: E402

from curlnav.bench.worlds import NavWorld  # noqa: E402
from curlnav.sim.world import Footprint  # noqa: E402

MODE_COLOURS = {"sparse": "red", "dense": "darkorange", "escape": "tab:purple"}
OTHER = "tab:gray"
MOVER = "tab:cyan"  # moving obstacles


def plot_run(nav: NavWorld, result: dict, footprint: Footprint, path: str | Path) -> Path:
    """Draw `result` (from run_world with record_path) in `nav` to the PNG `path`."""
    poses = np.asarray(result["path"], dtype=float)
    modes = result["path_modes"]
    fig, ax = plt.subplots(figsize=(4.5, 8.0))
    c = nav.world.circles
    ax.add_collection(
        PatchCollection([Circle((x, y), r) for x, y, r in c], facecolor="black", edgecolor="black", zorder=3)
    )
    w = nav.world
    if w.has_movers:  # each mover's lane, and the movers where they are at the run's end
        ax.add_collection(
            LineCollection(list(w.movers[:, :4].reshape(-1, 2, 2)), colors=MOVER, linewidths=1.0, linestyles="dashed")
        )
        ax.add_collection(
            PatchCollection([Circle((x, y), r) for x, y, r in w.movers_at(result["time_s"])], facecolor=MOVER, zorder=4)
        )
    ax.add_patch(Circle(nav.goal, nav.goal_radius_m, fill=False, edgecolor="green", lw=1.5))
    ax.plot(*nav.goal, "*", color="green", ms=12, zorder=4)
    ax.plot(*nav.start[:2], "o", color="green", ms=6, zorder=4)
    if len(poses) > 1:
        segs = np.stack([poses[:-1, :2], poses[1:, :2]], axis=1)
        colours = [MODE_COLOURS.get(m, OTHER) for m in modes[: len(segs)]]
        ax.add_collection(LineCollection(list(segs), colors=colours, linewidths=1.8, zorder=5))
    end = result["contact_pose"] or poses[-1]
    touched = result["contact_pose"] is not None
    ax.add_patch(
        Polygon(
            footprint.corners(*end), closed=True, zorder=6, fill=False, edgecolor="red" if touched else "blue", lw=1.5
        )
    )
    ax.set_aspect("equal")
    lane_x = np.concatenate([[-4.7, 0.2], w.movers[:, [0, 2]].ravel()])  # BARN's box and the lanes
    ax.set_xlim(lane_x.min() - 0.3, lane_x.max() + 0.3)
    ax.set_ylim(min(0.0, poses[:, 1].min() - 0.5), max(14.0, nav.goal[1] + 1.0))
    ax.set_title(
        f"{result['world']} {result.get('planner', '')}\n{result['outcome']}, "
        f"{result['time_s']:.1f} s, score {result['score']:.3f}",
        fontsize=9,
    )
    handles = [Line2D([], [], color=v, lw=2, label=k) for k, v in MODE_COLOURS.items()]
    ax.legend(handles=handles, loc="lower right", fontsize=7)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80, bbox_inches="tight")
    plt.close(fig)
    return path
