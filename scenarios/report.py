"""Benchmark reports: results.json, results.md (means with 95 % intervals) and plots.

`aggregate` groups episode records by (scenario, policy) and gives, per team metric, the mean
over seeds and the half-width of a 95 % Student-t interval (0 with one seed).
"""

from __future__ import annotations

import json
import math
import platform
from collections import defaultdict
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from cinema_env.rails import VirtualRail

TABLE_METRICS = (
    ("framing_error_px_median", "framing px (median)", 1.0),
    ("in_frame_fraction", "in frame %", 100.0),
    ("contour_error_m_rms", "contour m (RMS)", 1.0),
    ("progress_fraction", "progress %", 100.0),
    ("collisions", "collisions", 1.0),
    ("min_drone_separation_m", "min drone sep. m", 1.0),
    ("other_drone_in_image_fraction", "drone in image %", 100.0),
    ("act_ms_median", "act ms (median)", 1.0),
    ("real_time_factor", "real-time factor", 1.0),
    ("fallbacks", "fallbacks", 1.0),
    ("return", "return", 1.0),
)
PLOT_METRICS = (
    "framing_error_px_median", "contour_error_m_rms", "min_drone_separation_m",
    "other_drone_in_image_fraction", "act_ms_median", "return",
)


def mean_interval(values: list[float]) -> tuple[float, float]:
    """Mean and the half-width of its 95 % Student-t interval, ignoring NaNs."""
    finite = np.array([v for v in values if np.isfinite(v)], float)
    if finite.size == 0:
        return float("nan"), float("nan")
    if finite.size == 1:
        return float(finite[0]), 0.0
    half = stats.t.ppf(0.975, finite.size - 1) * finite.std(ddof=1) / math.sqrt(finite.size)
    return float(finite.mean()), float(half)


Summary = dict[tuple[str, str], dict[str, tuple[float, float]]]


def aggregate(records: list[dict[str, Any]]) -> Summary:
    """(scenario, policy) -> metric -> (mean, 95 % half-width) over seeds."""
    groups: dict[tuple[str, str], list[dict[str, float]]] = defaultdict(list)
    for record in records:
        groups[(record["scenario"], record["policy"])].append(record["team"])
    return {
        key: {
            name: mean_interval([t.get(name, float("nan")) for t in teams])
            for name in sorted({n for t in teams for n in t})
        }
        for key, teams in groups.items()
    }


def environment_info() -> dict[str, Any]:
    """Software versions and the machine, recorded with every result file."""
    versions: dict[str, str | None] = {}
    for package in ("cinema-env", "numpy", "casadi", "pybullet", "gymnasium", "pettingzoo",
                    "stable-baselines3", "torch", "ray"):
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            versions[package] = None
    import os

    return {
        "versions": versions,
        "python": platform.python_version(),
        "machine": {"platform": platform.platform(), "processor": platform.machine(),
                    "cpus": os.cpu_count()},
    }


def write_json(records: list[dict[str, Any]], path: Path, config: dict[str, Any]) -> None:
    """results.json: every episode record plus the configuration, versions and machine."""
    payload = {"config": config, **environment_info(), "records": records}
    path.write_text(json.dumps(payload, indent=1, allow_nan=True))


def markdown_table(records: list[dict[str, Any]]) -> str:
    """A table of means ± 95 % intervals over seeds, one row per scenario and policy."""
    summary = aggregate(records)
    seeds = defaultdict(set)
    for record in records:
        seeds[(record["scenario"], record["policy"])].add(record["seed"])
    header = "| scenario | policy | seeds | " + " | ".join(t for _, t, _ in TABLE_METRICS) + " |"
    rule = "|" + "---|" * (3 + len(TABLE_METRICS))
    rows = [header, rule]
    for (scenario, policy), metrics in sorted(summary.items()):
        cells = []
        for name, _, scale in TABLE_METRICS:
            mean, half = metrics.get(name, (float("nan"), float("nan")))
            cells.append("–" if not np.isfinite(mean) else _format(mean * scale, half * scale))
        rows.append(f"| {scenario} | {policy} | {len(seeds[(scenario, policy)])} | "
                    + " | ".join(cells) + " |")
    return "\n".join(rows) + "\n"


WORST_METRICS = (
    ("framing_error_px_median", "framing px (median)", 1.0),
    ("in_frame_fraction", "in frame %", 100.0),
    ("other_drone_in_image_fraction", "drone in image %", 100.0),
)
"""Per-drone metrics whose worst drone `worst_drone_table` names (the highest framing error
and drone-in-image fraction, the lowest in-frame fraction)."""


def per_drone_means(records: list[dict[str, Any]]) -> dict[tuple[str, str], dict[str, dict]]:
    """(scenario, policy) -> drone -> metric -> mean over seeds."""
    values: dict[tuple[str, str], dict[str, dict[str, list[float]]]] = defaultdict(
        lambda: defaultdict(lambda: defaultdict(list))
    )
    for record in records:
        for drone, metrics in record["drones"].items():
            for name, value in metrics.items():
                values[(record["scenario"], record["policy"])][drone][name].append(value)
    return {
        key: {drone: {name: float(np.nanmean(v)) if np.isfinite(v).any() else float("nan")
                      for name, v in metrics.items()} for drone, metrics in drones.items()}
        for key, drones in values.items()
    }


def worst_drone_table(records: list[dict[str, Any]]) -> str:
    """Per scenario and policy: each of `WORST_METRICS` for the team's worst drone (its
    mean over seeds, and which drone), the steps flown (mean over seeds) and the early ends
    (episodes that stopped before the shot's end: a collision or leaving the volume)."""
    drones = per_drone_means(records)
    episodes: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
    for record in records:
        episodes[(record["scenario"], record["policy"])].append(record)
    header = ("| scenario | policy | " + " | ".join(f"worst {t}" for _, t, _ in WORST_METRICS)
              + " | steps flown | early ends |")
    rows = [header, "|" + "---|" * (4 + len(WORST_METRICS))]
    for key in sorted(drones):
        cells = []
        for name, _, scale in WORST_METRICS:
            pick = min if name == "in_frame_fraction" else max
            finite = {
                d: m[name] for d, m in drones[key].items() if np.isfinite(m.get(name, np.nan))
            }
            if not finite:
                cells.append("–")
                continue
            drone = pick(finite, key=finite.__getitem__)
            cells.append(f"{finite[drone] * scale:.1f} ({drone})")
        group = episodes[key]
        steps = np.mean([r["team"]["steps"] for r in group])
        early = sum(bool(r["team"].get("terminated", 0.0)) for r in group)
        rows.append(f"| {key[0]} | {key[1]} | " + " | ".join(cells)
                    + f" | {steps:.0f} | {early} of {len(group)} |")
    return "\n".join(rows) + "\n"


PER_SEED_METRICS = (
    ("framing_error_px_median", "framing px (median)", 1.0, 1),
    ("in_frame_fraction", "in frame %", 100.0, 0),
    ("other_drone_in_image_fraction", "other drone in image %", 100.0, 1),
    ("subject_unoccluded_fraction", "unoccluded", 1.0, 2),
    ("collisions", "collisions", 1.0, 0),
    ("fallbacks", "fallbacks", 1.0, 0),
    ("alarms", "alarms", 1.0, 0),
)
"""Per-drone metrics that `per_seed_table` lists seed by seed (name, title, scale, digits)."""


def per_seed_table(records: list[dict[str, Any]]) -> str:
    """One row per scenario, policy and drone: each of `PER_SEED_METRICS` for every seed in
    seed order (comma-separated), and the seeds whose episode ended early."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
    for record in records:
        groups[(record["scenario"], record["policy"])].append(record)
    header = ("| scenario | policy | drone | " + " | ".join(t for _, t, _, _ in PER_SEED_METRICS)
              + " | early ends |")
    rows = [header, "|" + "---|" * (4 + len(PER_SEED_METRICS))]
    for key in sorted(groups):
        group = sorted(groups[key], key=lambda r: r["seed"])
        early = [str(r["seed"]) for r in group if r["team"].get("terminated", 0.0)]
        for drone in sorted(group[0]["drones"]):
            cells = []
            for name, _, scale, digits in PER_SEED_METRICS:
                values = [r["drones"].get(drone, {}).get(name, float("nan")) for r in group]
                cells.append(", ".join("–" if not np.isfinite(v) else f"{v * scale:.{digits}f}"
                                       for v in values))
            rows.append(f"| {key[0]} | {key[1]} | {drone} | " + " | ".join(cells)
                        + f" | {', '.join(early) or 'none'} |")
    return "\n".join(rows) + "\n"


def _format(mean: float, half: float) -> str:
    digits = 0 if abs(mean) >= 100 else 1 if abs(mean) >= 10 else 2
    return f"{mean:.{digits}f} ± {half:.{digits}f}"


def write_markdown(records: list[dict[str, Any]], path: Path, plots: list[str]) -> None:
    """results.md: the table and links to the plots."""
    lines = ["# Benchmark results", "",
             "Means over seeds with 95 % Student-t intervals; team values (minima for "
             "separations, sums for counts, means over drones otherwise).", "",
             markdown_table(records), "",
             "Worst drone per scenario and policy (per-drone means over seeds), steps flown "
             "and episodes that ended early (a collision or leaving the flight volume):", "",
             worst_drone_table(records), "",
             "Every drone, seed by seed (seeds in order):", "",
             per_seed_table(records), ""]
    lines += [f"![{Path(p).stem}]({Path(p).name})" for p in plots]
    path.write_text("\n".join(lines) + "\n")


def plot_metrics(records: list[dict[str, Any]], path: Path) -> None:
    """Grouped bars: each metric per scenario and policy, with 95 % intervals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    summary = aggregate(records)
    scenarios = sorted({s for s, _ in summary})
    policies = sorted({p for _, p in summary})
    fig, axes = plt.subplots(2, 3, figsize=(15, 7.5), constrained_layout=True)
    width = 0.8 / max(len(policies), 1)
    x = np.arange(len(scenarios))
    for ax, name in zip(axes.ravel(), PLOT_METRICS, strict=False):
        for j, policy in enumerate(policies):
            pairs = [summary.get((s, policy), {}).get(name, (np.nan, np.nan)) for s in scenarios]
            means, halves = [m for m, _ in pairs], [h for _, h in pairs]
            ax.bar(x + (j - (len(policies) - 1) / 2) * width, means, width, yerr=halves,
                   capsize=2, label=policy)
        ax.set_title(name)
        ax.set_xticks(x, scenarios, rotation=35, ha="right", fontsize=8)
        ax.grid(axis="y", alpha=0.3)
    axes.ravel()[0].legend(fontsize=8)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_top_views(records: list[dict[str, Any]], path: Path) -> None:
    """Top views (x east, y north) per scenario: obstacles, rails (the spline curves the drones
    fly, `cinema_env.rails.VirtualRail`) and each policy's paths for the lowest seed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Rectangle

    by_scenario: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for record in records:
        by_scenario[record["scenario"]].append(record)
    names = sorted(by_scenario)
    columns = min(4, len(names))
    rows = math.ceil(len(names) / columns)
    fig, axes = plt.subplots(rows, columns, figsize=(4.2 * columns, 4.0 * rows), squeeze=False,
                             constrained_layout=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, name in zip(axes.ravel(), names, strict=False):
        group = by_scenario[name]
        first = group[0]
        for shape in first["obstacles"]:
            if "box" in shape:
                cx, cy, hx, hy, yaw = shape["box"]
                ax.add_patch(Rectangle((cx - hx, cy - hy), 2 * hx, 2 * hy,
                                       angle=math.degrees(yaw), rotation_point="center",
                                       color="0.6"))
            else:
                cx, cy, r = shape["cylinder"]
                ax.add_patch(Circle((cx, cy), r, color="0.6"))
        for points in first["rails"]:
            rail = VirtualRail(np.array(points, float))
            curve = np.array([rail.point(t) for t in np.linspace(0.0, rail.length, 200)])
            ax.plot(curve[:, 0], curve[:, 1], "k--", lw=1)
        policies = sorted({r["policy"] for r in group})
        for j, policy in enumerate(policies):
            record = min((r for r in group if r["policy"] == policy), key=lambda r: r["seed"])
            for k, trajectory in enumerate(record["trajectories"].values()):
                t = np.array(trajectory)
                if len(t):
                    ax.plot(t[:, 0], t[:, 1], color=colors[j % len(colors)], lw=1.3,
                            label=policy if k == 0 else None)
        ax.set_title(name)
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    for ax in axes.ravel()[len(names):]:
        ax.axis("off")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_report(records: list[dict[str, Any]], out_dir: Path, config: dict[str, Any]) -> None:
    """results.json, results.md, metrics.png and top_views.png under `out_dir`."""
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json(records, out_dir / "results.json", config)
    plots = [str(out_dir / "metrics.png"), str(out_dir / "top_views.png")]
    plot_metrics(records, Path(plots[0]))
    plot_top_views(records, Path(plots[1]))
    write_markdown(records, out_dir / "results.md", plots)
