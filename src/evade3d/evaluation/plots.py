"""Figures of a sweep (the only evaluation module that imports matplotlib).

- ``rates.png``: success and collision rates per class, one bar per method, with the
  95 % Clopper–Pearson interval as error bars (one row of panels per fault);
- ``clearance.png``: histograms of each episode's minimum true clearance per method,
  with r_c and r marked.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from evade3d.config import VehicleConfig  # noqa: E402
from evade3d.evaluation.stats import ALL_CLASSES  # noqa: E402


def plot_rates(table: Sequence[dict], spec: Any, fault: str, axes) -> None:
    """Two panels (success, collision) of grouped bars with interval error bars."""
    cols = (*spec.classes, ALL_CLASSES)
    x = np.arange(len(cols))
    width = 0.8 / len(spec.methods)
    for ax, key in zip(axes, ("success", "collision"), strict=True):
        for j, m in enumerate(spec.methods):
            rows = [
                next(
                    r for r in table if r["fault"] == fault and r["method"] == m and r["class"] == c
                )
                for c in cols
            ]
            rate = np.array([r[f"{key}_rate"] for r in rows]) * 100
            lo = np.array([r[f"{key}_lo"] for r in rows]) * 100
            hi = np.array([r[f"{key}_hi"] for r in rows]) * 100
            ax.bar(
                x + (j - (len(spec.methods) - 1) / 2) * width,
                rate,
                width,
                yerr=np.vstack([rate - lo, hi - rate]),
                capsize=2,
                label=m,
            )
        ax.set_xticks(x, cols, rotation=30, ha="right")
        ax.set_ylabel(f"{key} rate (%)")
        ax.set_ylim(0, 105)
        ax.set_title(f"{key} rate, {fault} (95 % Clopper–Pearson)")
        ax.grid(axis="y", alpha=0.3)
    axes[0].legend(fontsize="small", ncol=len(spec.methods))


def plot_clearance(rows: Sequence[dict], spec: Any, ax) -> None:
    veh = VehicleConfig()
    values = [
        np.array([r["min_clearance"] for r in rows if r["method"] == m]) for m in spec.methods
    ]
    finite = np.concatenate([v[np.isfinite(v)] for v in values]) if values else np.empty(0)
    hi = float(np.percentile(finite, 99)) if len(finite) else 1.0
    bins = np.linspace(min(-10.0, float(finite.min()) if len(finite) else 0.0), max(hi, 30.0), 60)
    for m, v in zip(spec.methods, values, strict=True):
        ax.hist(np.clip(v[np.isfinite(v)], bins[0], bins[-1]), bins=bins, histtype="step", label=m)
    ax.axvline(veh.collision_radius, color="k", ls="--", lw=1, label="r_c")
    ax.axvline(veh.safety_radius, color="k", ls=":", lw=1, label="r")
    ax.set_xlabel("minimum true clearance over the episode (m)")
    ax.set_ylabel("episodes")
    ax.legend(fontsize="small")


def save_sweep_figures(
    table: Sequence[dict], rows: Sequence[dict], spec: Any, out_dir: Path
) -> dict[str, Path]:
    files = {"rates_png": out_dir / "rates.png", "clearance_png": out_dir / "clearance.png"}
    n = len(spec.faults)
    fig, axes = plt.subplots(n, 2, figsize=(14, 4.5 * n), squeeze=False)
    for i, fault in enumerate(spec.faults):
        plot_rates(table, spec, fault, axes[i])
    fig.tight_layout()
    fig.savefig(files["rates_png"], dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(8, 4.5))
    plot_clearance([r for r in rows if r["fault"] == spec.faults[0]], spec, ax)
    ax.set_title(f"minimum clearance per episode, {spec.faults[0]}")
    fig.tight_layout()
    fig.savefig(files["clearance_png"], dpi=110)
    plt.close(fig)
    return files
