#!/usr/bin/env python3
"""Measure docs/ROBUSTNESS.md: the controller against a plant that differs from its model.

Every figure comes from `ballbot sweep` (10 noise seeds per point, every core, resumable):

* for each model error, one sweep of station keeping and one of lift-10kg-2dof over its values,
  with the daemon's controller (the ball-position integral, pole 0.3 rad/s) and, for the
  lift, the thesis's pure PD beside it;
* the push table: push-recovery-2dof over impulse x payload at three heights.

It writes the tables (Markdown) to docs/robustness/tables.md and the plots to docs/robustness/.
Needs the release `ballbot` binary (`cargo build --release`) and matplotlib
(`pip install matplotlib`). Run from the repository: `python3 scripts/robustness.py`; an
interrupted run resumes (the sweeps' journals are in out/robustness/).
"""

from __future__ import annotations

import csv
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, List, Sequence, Tuple

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
BIN = ROOT / "target" / "release" / "ballbot"
OUT = ROOT / "out" / "robustness"
DOCS = ROOT / "docs" / "robustness"
SEEDS = 10


@dataclass(frozen=True)
class Error:
    key: str
    label: str
    nominal: float
    values: Tuple[float, ...]


def span(lo: float, hi: float, n: int) -> Tuple[float, ...]:
    return tuple(round(lo + (hi - lo) * k / (n - 1), 6) for k in range(n))


ERRORS: Tuple[Error, ...] = (
    Error("plant_body_mass_scale", "body mass scale", 1.0, (0.4, 0.6, 0.7, 0.8, 0.85, 0.9, 0.95, 1.0, 1.05, 1.1, 1.2, 1.3, 1.4, 1.6, 2.0)),
    Error("plant_body_com_x_m", "body COM forward (m)", 0.0, span(-0.12, 0.12, 13)),
    Error("plant_body_com_z_m", "body COM up (m)", 0.0, (-0.3, -0.2, -0.1, -0.05, -0.02, 0.0, 0.02, 0.05, 0.1, 0.2, 0.3, 0.5)),
    Error("plant_arm_mass_scale", "arm mass scale", 1.0, (0.25, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0)),
    Error("plant_ball_radius_scale", "ball radius scale", 1.0, span(0.8, 1.2, 9)),
    Error("plant_drive_delay_ms", "extra drive delay (ms)", 0.0, span(0.0, 50.0, 11)),
    Error("plant_current_lag_scale", "current-loop lag scale", 1.0, (0.0, 1.0, 5.0, 10.0, 20.0, 40.0, 60.0, 80.0, 100.0)),
    Error("plant_imu_bias_x_deg", "IMU lean bias x (deg)", 0.0, span(-5.0, 5.0, 11)),
    Error("plant_floor_slope_x_deg", "floor slope x (deg)", 0.0, span(-10.0, 10.0, 11)),
    Error("plant_floor_friction", "ball-floor friction (0: no slip)", 0.0, (0.02, 0.025, 0.03, 0.04, 0.05, 0.07, 0.1, 0.2, 0.5, 1.0, 0.0)),
    Error("plant_rolling_resistance", "rolling resistance", 0.0, (0.0, 0.01, 0.02, 0.05, 0.1, 0.2)),
)

# The lift starts at 8 s, once the start (balancing from upright, the error unknown) has
# settled: Fig. 3.7 measures the lift of a robot that was station-keeping before it.
SETTLED = ("lift_start_s=8", "duration_s=16")


@dataclass(frozen=True)
class Case:
    name: str
    scenario: str
    fixed: Tuple[str, ...]
    target: str

    def meets(self, row: Dict[str, float]) -> bool:
        if row["fell"]:
            return False
        if self.name == "station":
            return row["ball_error_from_lift_m"] <= 0.01
        return row["ball_error_from_lift_m"] <= 0.045 and row["ball_error_steady_m"] <= 0.02


CASES: Tuple[Case, ...] = (
    Case("station", "lift-10kg-2dof", ("payload_kg=0", "lift_deg=0", "outer_integral=0.3") + SETTLED, "ball within 0.01 m (3.3.1)"),
    Case("lift", "lift-10kg-2dof", ("outer_integral=0.3",) + SETTLED, "ball within 0.045 m, 0.02 m steady (3.3.1, Fig. 3.7)"),
    Case("lift-pd", "lift-10kg-2dof", ("outer_integral=0",) + SETTLED, "the same, with the thesis's pure PD (the ablation)"),
)

PAYLOADS = (0.0, 5.0, 10.0, 15.0)
HEIGHTS = (0.8, 1.0, 1.2)
IMPULSES = span(20.0, 160.0, 15)


def fmt(x: float) -> str:
    return f"{x:g}"


def sweep(name: str, scenario: str, grid: Sequence[Tuple[str, Sequence[float]]], fixed: Sequence[str]) -> List[Dict[str, float]]:
    """Run (or resume) one `ballbot sweep` and return its rows with numbers parsed."""
    out = OUT / f"{name}.csv"
    cmd = [str(BIN), "sweep", scenario, "--seeds", str(SEEDS), "--out", str(out)]
    for key, values in grid:
        cmd += ["--grid", f"{key}={','.join(fmt(v) for v in values)}"]
    for f in fixed:
        cmd += ["--set", f]
    print(f"== {name}: {scenario} {' '.join(cmd[3:])}", file=sys.stderr, flush=True)
    subprocess.run(cmd, check=True)
    with out.open() as f:
        return [{k: float(v) if v != "" else float("nan") for k, v in r.items()} for r in csv.DictReader(f)]


def by_value(rows: List[Dict[str, float]], key: str) -> Dict[float, List[Dict[str, float]]]:
    out: Dict[float, List[Dict[str, float]]] = {}
    for r in rows:
        out.setdefault(r[key], []).append(r)
    return out


def held_range(error: Error, case: Case, groups: Dict[float, List[Dict[str, float]]]) -> Tuple[str, str]:
    """The contiguous values around nominal at which every seed meets the target, and the
    values nearest nominal at which some seed falls."""
    order = list(error.values)
    ok = [all(case.meets(r) for r in groups[v]) for v in order]
    fell = [any(r["fell"] for r in groups[v]) for v in order]
    i0 = order.index(error.nominal)
    if not ok[i0]:
        met = "not met at nominal"
    else:
        lo = hi = i0
        while lo - 1 >= 0 and ok[lo - 1] and (error.key != "plant_floor_friction" or lo - 1 < i0):
            lo -= 1
        while hi + 1 < len(order) and ok[hi + 1]:
            hi += 1
        if error.key == "plant_floor_friction":
            met = f">= {fmt(order[lo])}" if lo < i0 else "only without slip"
        else:
            met = f"{fmt(order[lo])} .. {fmt(order[hi])}"
            met += " (whole range)" if lo == 0 and hi == len(order) - 1 else ""
    below = [v for v, f in zip(order[:i0], fell[:i0]) if f]
    above = [v for v, f in zip(order[i0 + 1 :], fell[i0 + 1 :]) if f]
    parts = []
    if error.key == "plant_floor_friction":
        if below:
            parts.append(f"<= {fmt(max(below))}")
    else:
        if below:
            parts.append(f"<= {fmt(max(below))}")
        if above:
            parts.append(f">= {fmt(min(above))}")
    return met, ", ".join(parts) if parts else "none in range"


def plot_ranges(results: Dict[Tuple[str, str], Dict[float, List[Dict[str, float]]]]) -> None:
    cols = 3
    rows = (len(ERRORS) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 3.6 * rows), squeeze=False)
    colours = {"station": "tab:blue", "lift": "tab:green", "lift-pd": "tab:orange"}
    for ax, error in zip(axes.flat, ERRORS):
        xs = list(error.values)
        pos = list(range(len(xs))) if error.key == "plant_floor_friction" else xs
        for case in CASES:
            groups = results[(error.key, case.name)]
            fell = [any(r["fell"] for r in groups[v]) for v in xs]
            # A run that fell has no error to show: it is marked at the top instead.
            nan = float("nan")
            worst = [nan if f else max(r["ball_error_from_lift_m"] for r in groups[v]) for v, f in zip(xs, fell)]
            ax.plot(pos, worst, "o-", ms=3, color=colours[case.name], label=f"{case.name}: worst of {SEEDS} seeds from 8 s")
            if case.name == "station":
                start = [nan if f else max(r["ball_error_max_m"] for r in groups[v]) for v, f in zip(xs, fell)]
                ax.plot(pos, start, ":", color="grey", label="the start from upright, the error unknown (0-8 s)")
            falls = [p for p, f in zip(pos, fell) if f]
            if falls:
                ax.plot(falls, [2.0] * len(falls), "x", color="red", ms=8, mew=2)
        ax.axhline(0.045, color="tab:green", ls="--", lw=0.8)
        ax.axhline(0.01, color="tab:blue", ls="--", lw=0.8)
        ax.set_yscale("log")
        ax.set_ylim(1e-3, 3.0)
        ax.set_title(error.label, fontsize=10)
        ax.set_ylabel("ball error max (m)", fontsize=8)
        if error.key == "plant_floor_friction":
            ax.set_xticks(pos)
            ax.set_xticklabels([fmt(v) if v else "grip" for v in xs], fontsize=7, rotation=45)
        ax.axvline(pos[xs.index(error.nominal)], color="grey", lw=0.8)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(ERRORS) :]:
        ax.axis("off")
    handles, labels = axes[0][0].get_legend_handles_labels()
    handles.append(plt.Line2D([], [], marker="x", color="red", ls="", mew=2))
    labels.append("some seed fell (any case)")
    fig.legend(handles, labels, loc="lower right", fontsize=9)
    fig.suptitle("The controller against a plant that is not its model: worst ball error over 10 seeds from the lift's "
                 "start at 8 s (dashed: thesis targets 0.045 m lift, 0.01 m station keeping; grey: nominal)", fontsize=11)
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    fig.savefig(DOCS / "ranges.png", dpi=90)
    plt.close(fig)


def main() -> None:
    if not BIN.exists():
        sys.exit(f"{BIN} missing: run `cargo build --release` first")
    OUT.mkdir(parents=True, exist_ok=True)
    DOCS.mkdir(parents=True, exist_ok=True)
    results: Dict[Tuple[str, str], Dict[float, List[Dict[str, float]]]] = {}
    lines = ["| model error | nominal | station keeping met | lift-10kg-2dof met | lift, pure PD met | falls (daemon's controller) |", "|---|---|---|---|---|---|"]
    for error in ERRORS:
        cells = []
        falls = ""
        for case in CASES:
            rows = sweep(f"r-{case.name}-{error.key}", case.scenario, [(error.key, error.values)], case.fixed)
            groups = by_value(rows, error.key)
            results[(error.key, case.name)] = groups
            met, fell = held_range(error, case, groups)
            cells.append(met)
            if case.name == "lift":
                falls = fell
            elif case.name == "station" and fell != "none in range":
                falls = f"station {fell}; "
        lines.append(f"| {error.label} (`{error.key}`) | {fmt(error.nominal)} | " + " | ".join(cells) + f" | {falls} |")
    plot_ranges(results)

    push_lines = ["| payload (kg) | " + " | ".join(f"{fmt(h)} m" for h in HEIGHTS) + " |", "|---|" + "---|" * len(HEIGHTS)]
    held: Dict[Tuple[float, float], float] = {}
    for h in HEIGHTS:
        rows = sweep(f"push-h{fmt(h)}", "push-recovery-2dof", [("push_ns", IMPULSES), ("payload_kg", PAYLOADS)],
                     ("outer_integral=0.3", f"push_height_m={fmt(h)}"))
        for m in PAYLOADS:
            best = 0.0
            for j in IMPULSES:
                group = [r for r in rows if r["push_ns"] == j and r["payload_kg"] == m]
                if any(r["fell"] for r in group):
                    break
                best = j
            held[(m, h)] = best
    for m in PAYLOADS:
        push_lines.append(f"| {fmt(m)} | " + " | ".join(f"{fmt(held[(m, h)])} N s" for h in HEIGHTS) + " |")
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for h in HEIGHTS:
        ax.plot(PAYLOADS, [held[(m, h)] for m in PAYLOADS], "o-", label=f"push {fmt(h)} m above the ball centre")
    ax.set_xlabel("payload held at 80 deg (kg)")
    ax.set_ylabel(f"largest impulse held on all {SEEDS} seeds (N s)")
    ax.set_title("push-recovery-2dof: 0.1 s pushes, the daemon's controller")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(DOCS / "push.png", dpi=90)
    plt.close(fig)

    text = "## Ranges\n\n" + "\n".join(lines) + "\n\n## Push table\n\n" + "\n".join(push_lines) + "\n"
    (DOCS / "tables.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
