"""summary.md and its plots, from results.parquet alone.

- ``errors.png``: the RMS tracking error of every completed flight, one box per gust
  level and vehicle, the runs themselves on top;
- ``tf_grid.png``: t_f over each grid's displacements (north, east), one panel per limit
  set (only for campaigns with grids);
- failures listed with their reasons.
"""

from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq

from campaign.results import TABLE


def _fmt(v: Any, digits: int = 3) -> str:
    return "n/a" if v is None or (isinstance(v, float) and not math.isfinite(v)) else \
        f"{v:.{digits}f}"


def write_summary(out: Path, name: str) -> Path:
    rows = pq.read_table(out / TABLE).to_pylist() if (out / TABLE).exists() else []
    figures = []
    flown = [r for r in rows if r["status"] == "ok" and r["rms_error_m"] is not None]
    if flown:
        figures.append(_errors_plot(out, flown))
    grid = [r for r in rows if r["displacement_north_m"] is not None and r["tf_s"] is not None]
    if grid:
        figures.append(_grid_plot(out, grid))
    ok = [r for r in rows if r["status"] == "ok"]
    failed = [r for r in rows if r["status"] != "ok"]
    lines = [f"# Campaign `{name}`", "",
             f"- {len(rows)} runs: {len(ok)} ok, {len(failed)} failed; "
             f"{sum(1 for r in ok if r['aborted'])} of the ok flights aborted "
             f"({sum(1 for r in ok if r['failsafe'])} by the vehicle's failsafe)",
             f"- plans: {len({r['plan_id'] for r in rows})}; t_f "
             f"{_span([r['tf_s'] for r in rows])} s; solve time "
             f"{_span([r['solve_time_s'] for r in rows])} s",
             f"- flights: wall time {_span([r['wall_time_s'] for r in rows])} s per run, on "
             f"{len({r['worker'] for r in rows})} workers", ""]
    lines += ["## Tracking error (RMS, m) by gust level and vehicle", "",
              "| vehicle | gust (m/s) | runs | median | max |", "|---|---|---|---|---|"]
    groups: dict[tuple[str, float], list[float]] = defaultdict(list)
    for r in flown:
        groups[(r["vehicle"], r["gust_m_s"])].append(r["rms_error_m"])
    for (vehicle, gust), values in sorted(groups.items()):
        values.sort()
        lines.append(f"| {vehicle} | {gust:g} | {len(values)} | "
                     f"{_fmt(values[len(values) // 2])} | {_fmt(values[-1])} |")
    lines.append("")
    for fig in figures:
        lines += [f"![{fig.stem}]({fig.name})", ""]
    if failed:
        lines += ["## Failures", "", "| run | plan | seed | gust (m/s) | why |",
                  "|---|---|---|---|---|"]
        for r in sorted(failed, key=lambda r: (r["plan_name"], r["seed"])):
            why = str(r["status"]).replace("|", "/").replace("\n", " ")[:300]
            lines.append(f"| {r['run_id']} | {r['plan_name']} | {r['seed']} | "
                         f"{r['gust_m_s']:g} | {why} |")
        lines.append("")
    aborted = [r for r in ok if r["aborted"]]
    if aborted:
        lines += ["## Aborted flights", ""]
        lines += [f"- {r['run_id']} ({r['plan_name']}, seed {r['seed']}): {r['reason']}"
                  for r in aborted[:50]]
        lines.append("")
    path = out / "summary.md"
    tmp = out / ".tmp-summary.md"
    tmp.write_text("\n".join(lines))
    tmp.replace(path)
    return path


def _span(values: list[Any]) -> str:
    v = [x for x in values if x is not None]
    return "n/a" if not v else f"{min(v):.3f}..{max(v):.3f}"


def _errors_plot(out: Path, rows: list[dict[str, Any]]) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups: dict[tuple[str, float], list[float]] = defaultdict(list)
    for r in rows:
        groups[(r["vehicle"], r["gust_m_s"])].append(r["rms_error_m"])
    keys = sorted(groups)
    fig, ax = plt.subplots(figsize=(max(4.0, 1.4 * len(keys) + 2), 4))
    ax.boxplot([groups[k] for k in keys], showfliers=False)
    for i, k in enumerate(keys, start=1):
        ax.plot([i] * len(groups[k]), groups[k], "o", alpha=0.5, markersize=4)
    ax.set_xticks(range(1, len(keys) + 1), [f"{v}\ngust {g:g} m/s" for v, g in keys])
    ax.set_ylabel("RMS position error (m)")
    ax.set_title("Tracking error per gust level and vehicle")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path = out / "errors.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _grid_plot(out: Path, rows: list[dict[str, Any]]) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    by_limits: dict[str, dict[tuple[float, float], float]] = defaultdict(dict)
    for r in rows:
        by_limits[f"{r['plan_group']} / {r['limits']}"][
            (r["displacement_east_m"], r["displacement_north_m"])] = r["tf_s"]
    names = sorted(by_limits)
    fig, axes = plt.subplots(1, len(names), figsize=(4.2 * len(names), 4), squeeze=False)
    for ax, name in zip(axes[0], names, strict=True):
        pts = by_limits[name]
        xs, ys = zip(*pts, strict=True)
        tf = list(pts.values())
        sc = ax.scatter(xs, ys, c=tf, s=120, cmap="viridis")
        for (x, y), t in pts.items():
            ax.annotate(f"{t:.2f}", (x, y), textcoords="offset points", xytext=(0, 9),
                        ha="center", fontsize=8)
        ax.set_xlabel("east (m)")
        ax.set_ylabel("north (m)")
        ax.set_title(name)
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
        fig.colorbar(sc, ax=ax, label="t_f (s)")
    fig.suptitle("Minimum time over the grid's displacements")
    fig.tight_layout()
    path = out / "tf_grid.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
