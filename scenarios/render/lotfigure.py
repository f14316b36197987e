"""One way to draw the lot and trajectories on a top view (matplotlib, world frame, metres).

Used by ``parking-data plot`` (recorded routes), the expert's style plot and the closed-loop
report's ``trajectories.png``. matplotlib is imported only when a figure is made.
"""

from __future__ import annotations

import numpy as np

from scenarios.core.geometry import box_corners
from scenarios.render.lotmap import agent_shapes, lot_shapes


def pyplot():
    """matplotlib.pyplot on the non-interactive Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def draw_lot(ax, *, surface: bool = True, line_colour="white", kerbs: bool = True,
             zorder: int = 1, bays: bool = False) -> None:
    """The lot's surface (grey rectangle), slot lines and kerbs: the shapes of the window's
    map (scenarios.render.lotmap.lot_shapes), in world metres; the parallel bays with ``bays``."""
    for sh in lot_shapes(bays=bays):
        if sh.layer == "lot" and surface:
            from matplotlib.patches import Rectangle

            x0, x1, y0, y1 = sh.points[0]
            ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fc="#d9d9d9", ec="none"))
        elif sh.layer == "paint" or (sh.layer == "kerb" and kerbs):
            (x0, y0), (x1, y1) = sh.points
            colour, lw = (line_colour, 0.8) if sh.layer == "paint" else ("#666666", 1.5)
            ax.plot([x0, x1], [y0, y1], color=colour, lw=lw, zorder=zorder)


def draw_box(ax, x: float, y: float, yaw: float, half_length: float, half_width: float,
             **kw):
    """An oriented box (a car, a slot) as a filled polygon patch; ``kw`` go to the patch."""
    from matplotlib.patches import Polygon

    return ax.add_patch(Polygon(box_corners(x, y, yaw, half_length, half_width), closed=True,
                                **kw))


def draw_outline(ax, x: float, y: float, yaw: float, half_length: float, half_width: float,
                 **kw) -> None:
    """An oriented box as a closed line (``kw`` go to ``ax.plot``)."""
    c = box_corners(x, y, yaw, half_length, half_width)
    ax.plot(*np.vstack([c, c[:1]]).T, **kw)


def draw_agents(ax, agents, poses, *, zorder: int = 6, alpha: float = 0.9) -> None:
    """The moving agents at ``poses`` ((N, 4) [x, y, yaw, visible]) in their colours: a car
    as its box, a pedestrian as a dot (scenarios.render.lotmap.agent_shapes), outlined in black."""
    from matplotlib.patches import Circle, Polygon

    for sh in agent_shapes(agents, poses):
        if sh.kind == "circle":
            ax.add_patch(Circle(sh.points[0], sh.radius_m, fc=sh.colour, ec="black", lw=0.6,
                                alpha=alpha, zorder=zorder))
        else:
            ax.add_patch(Polygon(sh.points, closed=True, fc=sh.colour, ec="black", lw=0.6,
                                 alpha=alpha, zorder=zorder))


def draw_agent_tracks(ax, agents, poses, *, zorder: int = 3) -> None:
    """Where each moving agent went: its visible poses over the frames ``poses``
    (T, N, 4) as a thin line in its colour (dashed for a pedestrian)."""
    poses = np.asarray(poses, dtype=float)
    for k, a in enumerate(agents):
        get = a.get if isinstance(a, dict) else lambda n, _a=a: getattr(_a, n)
        seen = poses[:, k, 3] > 0.5
        if seen.any():
            ax.plot(poses[seen, k, 0], poses[seen, k, 1], color=tuple(get("colour")), lw=0.8,
                    ls="--" if get("kind") == "pedestrian" else "-", zorder=zorder)


def draw_trajectory(ax, x, y, colour, *, label=None, lw: float = 1.2, start_dot: bool = False,
                    end_dot: bool = False, zorder: int = 4) -> None:
    """A path of the footprint centre; optional dots at its start and its end."""
    ax.plot(x, y, color=colour, lw=lw, zorder=zorder, label=label)
    if start_dot:
        ax.plot(x[0], y[0], "o", color=colour, ms=4, zorder=zorder + 1)
    if end_dot:
        ax.plot(x[-1], y[-1], "o", color=colour, ms=4, mfc="none", zorder=zorder + 1)


def finish(fig, ax, path, *, title: str, xlim, ylim, legend: dict | None = None,
           xlabel: str = "x (m, world)", ylabel: str = "y (m, world)", tight: bool = True,
           dpi: int = 110) -> None:
    """Equal axes, labels, title, optional legend, save to ``path`` and close the figure."""
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_aspect("equal")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    if legend is not None:
        ax.legend(**legend)
    if tight:
        fig.savefig(path, dpi=dpi, bbox_inches="tight")
    else:
        fig.tight_layout()
        fig.savefig(path, dpi=dpi)
    pyplot().close(fig)
