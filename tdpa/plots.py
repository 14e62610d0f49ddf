"""Figures in the style of the paper: MSE over RTT (Fig. 7) and a run's paths and PC activity (Fig. 8)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only, no display needed
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from common.errors import ConfigError  # noqa: E402
from common.runlog import load  # noqa: E402
from tdpa.sweep import aggregate  # noqa: E402

_COLORS = {"no-tdpa": "tab:gray", "baseline": "tab:red", "modified": "tab:blue"}


def mse_vs_rtt(rows: list[dict[str, Any]], path: Path, title: str = "") -> Path:
    """Fig. 7: in-plane MSE over RTT per variant; mean over stable seeds with min-max bars; unstable marked x."""
    agg = [a for a in aggregate(rows) if a["network"] == f"{a['rtt_ms']:g}"]  # RTT points; presets have no x
    fig, ax = plt.subplots(figsize=(7, 4.2))
    top = max((a["mse_max"] for a in agg if a["mse_max"]), default=1e-3)
    for variant in dict.fromkeys(a["variant"] for a in agg):
        pts = sorted((a for a in agg if a["variant"] == variant), key=lambda a: a["rtt_ms"])
        good = [a for a in pts if a["mse_mean"] is not None]
        color = _COLORS.get(variant)
        if good:
            x = [a["rtt_ms"] for a in good]
            y = np.array([a["mse_mean"] for a in good])
            # (clipped: with identical seeds the mean can round to just below the minimum)
            err = np.maximum(np.array([[a["mse_mean"] - a["mse_min"], a["mse_max"] - a["mse_mean"]] for a in good]).T, 0.0)
            ax.errorbar(x, y, yerr=err, marker="o", capsize=3, label=variant, color=color)
        bad = [a["rtt_ms"] for a in pts if a["stable"] < a["runs"]]
        if bad:
            ax.scatter(bad, [top * 1.6] * len(bad), marker="x", color=color or "k",
                       label=f"{variant}: unstable seed(s)")
    ax.set_yscale("log")
    ax.set_xlabel("round-trip delay [ms]")
    ax.set_ylabel("MSE of the tool in the table plane [m²]")
    ax.set_title(title or "Tracking error over round-trip delay (cf. paper Fig. 7)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def run_figure(run_dirs: list[Path], path: Path) -> Path:
    """Fig. 8: per run (a column), the paths in the table plane, the height above the table, alpha and beta."""
    runs = []
    for d in run_dirs:
        if not (d / "log.npz").is_file() or not (d / "summary.json").is_file():
            raise ConfigError(f"{d}: not a run folder (needs log.npz and summary.json from `tdpa sim`)")
        runs.append((load(d / "log.npz"), json.loads((d / "summary.json").read_text(encoding="utf-8"))))
    fig, axes = plt.subplots(4, len(runs), figsize=(5.2 * len(runs), 11), squeeze=False)
    for col, (log, s) in enumerate(runs):
        ref = s.get("config", {}).get("reference", {})
        surface = ref.get("center", [0, 0, 0])[2] if ref.get("kind") == "circle" else None
        t = log["t"]
        ax = axes[0, col]
        ax.plot(log["x_ref"][:, 0], log["x_ref"][:, 1], "k--", lw=1, label="x_ref")
        ax.plot(log["x_c"][:, 0], log["x_c"][:, 1], color="tab:red", lw=0.8, label="x_c (cloud)")
        ax.plot(log["x_r"][:, 0], log["x_r"][:, 1], color="tab:blue", lw=0.8, label="x_r (robot)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_title(f"{s['scenario']} [{s['variant']}], MSE {s.get('mse_m2') or float('nan'):.2e} m²")
        ax.legend(fontsize=7)
        ax = axes[1, col]
        z0 = surface if surface is not None else 0.0
        ax.plot(t, (log["x_c"][:, 2] - z0) * 1e3, color="tab:red", lw=0.8, label="cloud x_c")
        ax.plot(t, (log["x_r"][:, 2] - z0) * 1e3, color="tab:blue", lw=0.8, label="robot x_r")
        ax.plot(t, (log["x_ref"][:, 2] - z0) * 1e3, "k--", lw=1, label="reference")
        ax.axhline(0.0, color="saddlebrown", lw=1.5, label="table contact")
        ax.set_ylabel("height above table [mm]" if surface is not None else "z [mm]")
        ax.legend(fontsize=7)
        axes[2, col].plot(t, log["alpha"], color="tab:green", lw=0.6)
        axes[2, col].set_ylabel("α [N·m·s/rad]")
        axes[3, col].plot(t, log["beta"], color="tab:purple", lw=0.6)
        axes[3, col].set_ylabel("β [rad/(N·m·s)]")
        axes[3, col].set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
