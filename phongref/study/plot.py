"""The trade as a picture: error against frame time, one curve per shading model, the Pareto front marked.

One panel per lighting set-up (columns) and image size (rows), for one
interpolation mode; in each, a shading model's points on one backend are
joined in order of tessellation level and labelled with it, colour by
shading model, marker by backend.  The Pareto front, the configurations no
other one beats on both time and error, is the black staircase.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

COLOURS = {"flat": "tab:green", "gouraud": "tab:orange", "phong": "tab:blue"}
MARKERS = {"gpu": "o", "cpu-float32": "s", "cpu-float64": "^"}


def pareto(points: Sequence[tuple[float, float]]) -> list[int]:
    """Indices of the points (time, error) that no other point beats in both, by increasing time."""
    order = sorted(range(len(points)), key=lambda i: (points[i][0], points[i][1]))
    front, lowest = [], float("inf")
    for i in order:
        if points[i][1] < lowest:
            front.append(i)
            lowest = points[i][1]
    return front


def write_plot(records: Sequence[dict], path: str | Path, metric: str = "rms") -> Path:
    """Plot the sweep's records into a PNG at ``path``, written atomically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from phongref.cpu_ref.output import replaced_atomically

    interpolation = "perspective" if any(r["interpolation"] == "perspective" for r in records) else \
        records[0]["interpolation"]
    shown = [r for r in records if r["interpolation"] == interpolation and r["surface"] == records[0]["surface"]]
    lightings = list(dict.fromkeys(r["lighting"] for r in shown))
    sizes = list(dict.fromkeys(r["size"] for r in shown))
    fig, axes = plt.subplots(len(sizes), len(lightings), figsize=(5 * len(lightings), 4 * len(sizes)),
                             squeeze=False)
    for row, size in enumerate(sizes):
        for col, lighting in enumerate(lightings):
            _panel(axes[row][col], [r for r in shown if r["size"] == size and r["lighting"] == lighting], metric)
            axes[row][col].set_title(f"{lighting} (n = {_n(shown, lighting):g}), {size}x{size}, {interpolation}")
    fig.tight_layout()
    path = Path(path)
    with replaced_atomically(path) as tmp:
        fig.savefig(tmp, dpi=90)
    plt.close(fig)
    return path


def _n(records: Sequence[dict], lighting: str) -> float:
    return next(r["n"] for r in records if r["lighting"] == lighting)


def _panel(ax, records: Sequence[dict], metric: str) -> None:
    for model in COLOURS:
        for backend, marker in MARKERS.items():
            line = sorted((r for r in records if r["model"] == model and r["backend"] == backend),
                          key=lambda r: r["level"])
            if not line:
                continue
            ax.plot([r["ms"] for r in line], [max(r[metric], 1e-9) for r in line], marker=marker,
                    color=COLOURS[model], label=f"{model}, {backend}", linewidth=1, markersize=4)
            for r in line:
                ax.annotate(str(r["level"]), (r["ms"], max(r[metric], 1e-9)), fontsize=6,
                            xytext=(2, 2), textcoords="offset points")
    points = [(r["ms"], max(r[metric], 1e-9)) for r in records]
    front = [points[i] for i in pareto(points)]
    if front:
        ax.step([p[0] for p in front], [p[1] for p in front], where="post", color="black", linewidth=1.5,
                label="Pareto front", zorder=0)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("warm frame time (ms)")
    ax.set_ylabel(f"{metric} error against the exact surface")
    ax.legend(fontsize=6)
