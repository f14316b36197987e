"""Learning curves of the closed loop: TSR against training wall time and against the
number of expert frames, one line per series (behaviour cloning, DAgger, ...).

A point is one closed-loop test of one checkpoint: ``series``, ``label`` (the checkpoint,
e.g. ``e012``), ``wall_s`` (compute spent to make it: collection + training + DAgger),
``expert_frames`` (frames with an expert's command or label the trainer read), ``TSR`` and
``tasks``. ``parking-pipeline``'s report draws its rounds this way; a CSV of points from
several runs is drawn with::

    python -m trainer.loop.learning_curves docs/runs/closed-loop/points.csv docs/img/closed_loop_tsr.png
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

FIELDS = ("series", "label", "wall_s", "expert_frames", "TSR", "tasks")


def read_points(path: str | Path) -> list[dict]:
    """The points of a CSV with the columns of FIELDS (a header line first)."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError(f"{path}: no points")
    missing = set(FIELDS) - set(rows[0])
    if missing:
        raise ValueError(f"{path}: missing columns {', '.join(sorted(missing))}")
    out = []
    for i, r in enumerate(rows, 2):
        try:
            out.append({"series": r["series"], "label": r["label"],
                        "wall_s": float(r["wall_s"]), "expert_frames": int(r["expert_frames"]),
                        "TSR": float(r["TSR"]), "tasks": int(r["tasks"])})
        except ValueError:
            raise ValueError(f"{path}:{i}: wall_s, expert_frames, TSR and tasks must be "
                             "numbers") from None
    return out


def plot_curves(points: list[dict], path: str | Path, title: str = "",
                target: float | None = 90.0) -> Path:
    """Two panels (TSR vs wall hours, TSR vs expert frames), a line per series in the
    order of first appearance; each point labelled."""
    from scenarios.render.lotfigure import pyplot

    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    series: dict[str, list[dict]] = {}
    for p in points:
        series.setdefault(p["series"], []).append(p)
    for name, pts in series.items():
        for ax, key, scale in ((axes[0], "wall_s", 1 / 3600), (axes[1], "expert_frames", 1)):
            pts_k = sorted(pts, key=lambda p: p[key])
            xs = [p[key] * scale for p in pts_k]
            ys = [p["TSR"] for p in pts_k]
            line, = ax.plot(xs, ys, "o-", label=name)
            for x, y, p in zip(xs, ys, pts_k):
                ax.annotate(p["label"], (x, y), textcoords="offset points", xytext=(4, 4),
                            fontsize=7, color=line.get_color())
    for ax, xl in ((axes[0], "compute so far (h): collection + training + DAgger"),
                   (axes[1], "expert frames read by the trainer")):
        if target is not None:
            ax.axhline(target, color="grey", ls="--", lw=0.8)
        ax.set_xlabel(xl)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("closed-loop TSR (%)")
    axes[0].set_ylim(0, 100)
    axes[0].legend(loc="upper left", fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m trainer.loop.learning_curves", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("points", help="CSV with the columns " + ", ".join(FIELDS))
    ap.add_argument("out", help="the figure (.png)")
    ap.add_argument("--title", default="")
    a = ap.parse_args(argv)
    try:
        points = read_points(a.points)
    except (OSError, ValueError) as e:
        print(f"curves: {e}", file=sys.stderr)
        return 2
    print(plot_curves(points, a.out, a.title))
    return 0


if __name__ == "__main__":
    sys.exit(main())
