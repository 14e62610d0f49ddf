"""Figures in the style of the paper: MSE over RTT (Fig. 7) and a run's paths and PC activity (Fig. 8);
and of the second paper's tele-operation runs (its Figs. 2-9)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only, no display needed
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402
import numpy as np  # noqa: E402

from common.errors import ConfigError  # noqa: E402
from common.runtime.records import TELEOP_MARKER  # noqa: E402
from common.runtime.runlog import load  # noqa: E402
from tdpa.merge import merged_sample  # noqa: E402
from tdpa.sweep import aggregate  # noqa: E402

_COLORS = {"no-tdpa": "tab:gray", "baseline": "tab:red", "modified": "tab:blue"}
# the PCs' coefficients: a damping and an admittance (energy scheme), the share of a wave taken out (wave)
_COEF_LABELS = {"energy": ("α [N·m·s/rad]", "β [rad/(N·m·s)]"),
                "wave": ("α (1 − wave scale)", "β (1 − wave scale)")}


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


def _sim_summary(path: Path) -> dict[str, Any]:
    """A ``tdpa sim`` summary.json, or a ConfigError naming the file."""
    try:
        s = json.loads(path.read_text(encoding="utf-8"))
    except ValueError:  # not UTF-8 or not JSON
        raise ConfigError(f"{path}: not valid JSON") from None
    if not isinstance(s, dict) or not {"scenario", "variant"} <= set(s):
        raise ConfigError(f"{path}: not a `tdpa sim` summary (needs scenario and variant)")
    return s


def run_figure(run_dirs: list[Path], path: Path) -> Path:
    """Fig. 8: per run (a column), the paths in the table plane, the height above the table, alpha and beta."""
    runs = []
    for d in run_dirs:
        if not (d / "summary.json").is_file():
            raise ConfigError(f"{d}: not a run folder (needs the log and summary.json of `tdpa sim`)")
        runs.append((load(d), _sim_summary(d / "summary.json")))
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


PLOT_ROWS = 200_000  # rows a figure draws at most


def real_run_figure(out: Path, path: Path, *, scheme: str = "energy") -> Path:
    """A ``tdpa run``'s figure from OUT/robot's and OUT/cloud's logs, merged on the host clock as for
    the run's figures (:func:`tdpa.merge.merged_sample`). Left: the tool's paths in the plane it moved in
    most. Right, over the robot's time: the tracking error, alpha, beta, and the energies: the
    channel's E_obs with its passivity bound -(S1 + S2), and each port's balance W1, W2. The title
    comes from OUT/summary.json when there is one; ``scheme``: the TDPA scheme (the PCs' units)."""
    # a long run is drawn from every n-th row, at most PLOT_ROWS of them (the run's figures use every row)
    rows = merged_sample(out / "robot", out / "cloud", PLOT_ROWS)
    if rows is None:
        raise ConfigError(f"{out}: nothing to plot, the cloud never received a state packet")
    run = json.loads((out / "summary.json").read_text(encoding="utf-8")) if (out / "summary.json").is_file() else {}
    t = rows["t"]
    fig = plt.figure(figsize=(13, 8))
    grid = fig.add_gridspec(4, 2, width_ratios=(1.0, 1.4))
    ax = fig.add_subplot(grid[:, 0])
    spread = np.ptp(np.vstack([rows["x_ref"], rows["x_r"]]), axis=0)
    i, j = sorted(np.argsort(spread)[-2:])
    ref = rows["x_ref"][:, [i, j]]
    if np.ptp(ref, axis=0).max() > 0.0:
        ax.plot(ref[:, 0], ref[:, 1], "k--", lw=0.9, label="x_ref (reference)")
    else:  # a point reference: a line of no length would not show
        ax.plot(ref[:1, 0], ref[:1, 1], "kx", ms=9, label="x_ref (reference)")
    ax.plot(rows["x_c"][:, i], rows["x_c"][:, j], color="tab:red", lw=0.7, label="x_c (cloud's virtual robot)")
    ax.plot(rows["x_r"][:, i], rows["x_r"][:, j], color="tab:blue", lw=0.7, label="x_r (robot)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel(f"{'xyz'[i]} [m]")
    ax.set_ylabel(f"{'xyz'[j]} [m]")
    ax.set_title(f"tool paths in the {'xyz'[i]}-{'xyz'[j]} plane")
    ax.legend(fontsize=8, loc="upper right")
    axes = [fig.add_subplot(grid[0, 1])]
    axes += [fig.add_subplot(grid[k, 1], sharex=axes[0]) for k in (1, 2, 3)]
    axes[0].plot(t, np.linalg.norm(rows["x_r"] - rows["x_ref"], axis=1) * 1e3, color="tab:blue", lw=0.7)
    axes[0].set_ylabel("|x_r − x_ref|, 3-D [mm]")
    if run.get("evaluation_start_s"):
        axes[0].axvline(run["evaluation_start_s"], color="gray", ls=":", lw=1, label="MSE window starts")
    alpha_label, beta_label = _COEF_LABELS.get(scheme, ("α", "β"))
    for a, name, color, label, who in ((axes[1], "alpha", "tab:green", alpha_label, "α: the robot's PC"),
                                       (axes[2], "beta", "tab:purple", beta_label, "β: the cloud's PC")):
        coef = rows[name]
        acted = coef > 0
        a.set_ylabel(label)
        if acted.any():  # log scale, as the peaks are orders of magnitude above the typical values;
            # dots, as a PC may act every other cycle
            a.semilogy(t[acted], coef[acted], ".", color=color, ms=1.5,
                       label=f"{who}, acting in {acted.mean():.0%} of the cycles")
        else:
            a.plot(t, coef, color=color, lw=0.8, label=f"{who}, never acting")
    e = axes[3]
    e.plot(t, rows["E_obs"], color="k", lw=0.9, label="E_obs (channel)")
    e.plot(t, -(rows["S1"] + rows["S2"]), color="k", ls=":", lw=0.9, label="−(S1 + S2): E_obs stays above it")
    e.plot(t, rows["W1"], color="tab:green", lw=0.7, label="W1 (robot port)")
    e.plot(t, rows["W2"], color="tab:purple", lw=0.7, label="W2 (cloud port)")
    e.set_ylabel("energy [J]")
    e.set_xlabel("t [s] (robot node)")
    for a in axes[:-1]:
        a.tick_params(labelbottom=False)
    for a in axes:
        a.grid(True, alpha=0.3)
        if a.get_legend_handles_labels()[0]:
            a.legend(fontsize=8, loc="upper left" if a is e else "best", ncol=2 if a is e else 1,
                     markerscale=1 if a is e else 5)
    if run:
        mse = f"in-plane MSE {run['mse_m2']:.2e} m²" if run.get("mse_m2") is not None else "no MSE"
        passive = "passivity ok" if run.get("passivity_ok") else "passivity VIOLATED"
        fig.suptitle(f"{run['scenario']} [{run['variant']}] real run, netem: {run.get('netem') or 'none'}: "
                     f"{mse}, {passive}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _rms(value: float | None) -> str:
    """A summary's RMS [rad] for a title; n/a where the run had no such phase."""
    return "n/a" if value is None else f"{value:.4f} rad"


def teleop_figure(run_dirs: list[Path], path: Path) -> Path:
    """Tele-operation runs (cf. the second paper's Figs. 2-9), a column per ``tdpa sim`` folder of a
    tele-operation preset, over t [s]: the joints [rad] of the master q_m, the slave q_r and, while the
    slave is autonomous, its replay's target q_ref; the torques [N·m] of the human tau_h, the master's
    port tau_m and the slave tau_r (per joint up to two joints, else their norms) with the contact force
    [N] on a second axis when there is one; both PCs' coefficients alpha_m, alpha_s in [0, 1]; and the
    energies [J]: the channel's E_obs, the ports' balances Wm, Ws and the human's input E_h. Every row
    shades the autonomous spans (mode_s = 1) and marks each mode request. A long run is drawn from
    every n-th row, at most PLOT_ROWS of them."""
    runs = []
    for d in run_dirs:
        if not (d / "summary.json").is_file():
            raise ConfigError(f"{d}: not a run folder (needs the log and summary.json of `tdpa sim`)")
        log = load(d)
        if TELEOP_MARKER not in log:
            raise ConfigError(f"{d}: not a tele-operation run (its log has no q_m); plot it with run_figure")
        step = max(1, -(-len(log["t"]) // PLOT_ROWS))
        runs.append(({k: np.asarray(v[::step]) for k, v in log.items()}, _sim_summary(d / "summary.json")))
    return _teleop_columns(runs, path)


def excite_figure(run_dirs: list[Path], path: Path) -> Path:
    """Identification runs (docs/FUZZY.md), a column per ``tdpa sim`` folder of an excitation preset, over t [s]:
    the joints q_r [rad] and the PD's targets (dashed); the applied torque tau_applied [N·m]; and the external
    torque, the known push plus the contact torque, with the observer's estimate tau_ext_hat (dashed) when the
    run had one. Per joint up to three joints, else the norms. Drawn from every n-th row, at most PLOT_ROWS."""
    runs = []
    for d in run_dirs:
        log = load(d)
        if "q_target" not in log:
            raise ConfigError(f"{d}: not an identification run (its log has no q_target)")
        step = max(1, -(-len(log["t"]) // PLOT_ROWS))
        runs.append((d, {k: np.asarray(v[::step]) for k, v in log.items()}))
    fig, axes = plt.subplots(3, len(runs), figsize=(6 * len(runs), 8), sharex="col", squeeze=False)

    def lines(ax, t, solid, dashed, label: str, unit: str) -> None:
        per = solid.shape[1] <= 3
        for j, (a, b) in enumerate(zip(solid.T, dashed.T) if per else [(np.linalg.norm(solid, axis=1),
                                                                         np.linalg.norm(dashed, axis=1))]):
            (h,) = ax.plot(t, a, lw=1, label=f"{label} {j + 1}" if per else f"|{label}|")
            if np.isfinite(b).any():
                ax.plot(t, b, "--", lw=1, color=h.get_color())
        ax.set_ylabel(unit)
        ax.legend(fontsize=7, loc="upper right")

    for col, (d, a) in enumerate(runs):
        t = a["t"]
        top, mid, low = axes[:, col]
        top.set_title(str(d), fontsize=8)
        lines(top, t, a["q_r"], a["q_target"], "q", "joints [rad]")
        lines(mid, t, a["tau_applied"], np.full_like(a["tau_applied"], np.nan), "τ", "applied [N·m]")
        lines(low, t, a["tau_push"] + a["tau_ext_true"], a["tau_ext_hat"], "τ_ext", "external [N·m] (- - estimate)")
        low.set_xlabel("t [s]")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def real_teleop_figure(out: Path, path: Path) -> Path:
    """:func:`teleop_figure` of a ``tdpa run`` of a tele-operation preset, from OUT/robot's and OUT/operator's
    logs merged on the host clock (:func:`tdpa.merge.merged_sample`) and OUT/summary.json's figures."""
    rows = merged_sample(out / "robot", out / "operator", PLOT_ROWS)
    if rows is None:
        raise ConfigError(f"{out}: nothing to plot, the operator never received a slave packet")
    run = json.loads((out / "summary.json").read_text(encoding="utf-8")) if (out / "summary.json").is_file() else {}
    return _teleop_columns([(rows, {"variant": "", "scenario": "", **run})], path)


def _teleop_columns(runs: list[tuple[dict[str, np.ndarray], dict[str, Any]]], path: Path) -> Path:
    """The figure of :func:`teleop_figure`, a column per (log rows, summary)."""
    fig, axes = plt.subplots(4, len(runs), figsize=(6.5 * len(runs), 12), sharex="col", squeeze=False)
    for col, (log, s) in enumerate(runs):
        t = log["t"]
        n = log["q_m"].shape[1]
        auto = log["mode_s"] == 1
        # the autonomous spans, from the first row of each to its last
        edges = np.diff(np.r_[0, auto.astype(int), 0])
        spans = list(zip(t[np.flatnonzero(edges == 1)], t[np.flatnonzero(edges == -1) - 1]))
        requests = [m["t_req"] for m in s.get("modes", []) if m["t_req"] is not None]
        ax = axes[0, col]
        for i in range(n):
            color = f"C{i}"
            ax.plot(t, log["q_m"][:, i], color=color, lw=0.9, label=f"joint {i + 1}")
            ax.plot(t, log["q_r"][:, i], color=color, ls="--", lw=0.9)
            ax.plot(t, np.where(auto, log["q_ref"][:, i], np.nan), "k:", lw=1.2)
        styles = [plt.Line2D([], [], color="gray", lw=0.9, label="master q_m"),
                  plt.Line2D([], [], color="gray", ls="--", lw=0.9, label="slave q_r"),
                  plt.Line2D([], [], color="k", ls=":", lw=1.2, label="replay q_ref")]
        styles += [Patch(color="0.88", label="autonomous (mode_s = 1)")] if spans else []
        styles += [plt.Line2D([], [], color="gray", ls="-.", lw=0.8, label="mode request")] if requests else []
        ax.legend(handles=ax.get_legend_handles_labels()[0] + styles, fontsize=7, ncol=2, loc="best")
        ax.set_ylabel("joints [rad]")
        passive = "passivity ok" if s.get("passivity_ok") else "passivity VIOLATED"
        tele = s.get("config", {}).get("teleop", {})
        how = ", ".join([tele.get("tracker", {}).get("name", "?"), *(["raw positions"] if tele.get("channel") ==
                                                                     "raw-positions" else []),
                         *(["torque fed forward"] if tele.get("replay_torque") == "feedforward" else [])])
        ax.set_title(f"{s['scenario']} [{s['variant']}], {how}:\nteleop rms {_rms(s.get('teleop_rms_rad'))}, "
                     f"autonomous rms {_rms(s.get('autonomous_rms_rad'))}, {passive}", fontsize=9)
        ax = axes[1, col]
        signals = (("tau_h", "human τ_h", "tab:green"), ("tau_m", "master port τ_m", "tab:red"),
                   ("tau_r", "slave τ_r", "tab:blue"))
        joints = ("-", "--")  # up to two joints: the signal's color, the joint's line style
        for name, label, color in signals:
            if n <= len(joints):
                for i in range(n):
                    ax.plot(t, log[name][:, i], color=color, ls=joints[i], lw=0.7, label=None if i else label)
            else:
                ax.plot(t, np.linalg.norm(log[name], axis=1), color=color, lw=0.7, label=f"|{label}|")
        ax.set_ylabel("torque [N·m]")
        handles = ax.get_legend_handles_labels()[0]
        if n == len(joints):
            handles += [plt.Line2D([], [], color="gray", ls=ls, lw=0.7, label=f"joint {i + 1}")
                        for i, ls in enumerate(joints)]
        top = ax  # the legend goes on the axis drawn last, above every line
        if np.nanmax(log["f_contact"], initial=0.0) > 0.0:
            top = ax.twinx()
            handles += top.plot(t, log["f_contact"], color="saddlebrown", lw=0.7, label="contact force [N]")
            top.set_ylabel("contact force [N]", color="saddlebrown")
        top.legend(handles=handles, fontsize=7, ncol=3, loc="upper left")
        ax = axes[2, col]
        for name, label, color in (("alpha_m", "α_m: the master's PC", "tab:red"),
                                   ("alpha_s", "α_s: the slave's PC", "tab:blue")):
            acted = log[name] > 0  # dots, as a PC may act every other cycle
            ax.plot(t[acted], log[name][acted], ".", color=color, ms=1.5,
                    label=f"{label}, acting in {acted.mean():.1%} of the cycles")
        ax.set_ylim(-0.05, 1.05)
        ax.set_ylabel("PC coefficient (1 − wave scale)")
        ax.legend(fontsize=7, markerscale=5, loc="best")
        ax = axes[3, col]
        if np.isfinite(log["E_obs"]).any():
            ax.plot(t, log["E_obs"], color="k", lw=0.9, label="E_obs (channel)")
        ax.plot(t, log["Wm"], color="tab:red", lw=0.7, label="Wm (master port)")
        ax.plot(t, log["Ws"], color="tab:blue", lw=0.7, label="Ws (slave port)")
        ax.plot(t, log["E_h"], color="tab:green", lw=0.7, label="E_h (human, into the master)")
        ax.set_ylabel("energy [J]")
        ax.set_xlabel("t [s]")
        ax.legend(fontsize=7, ncol=2, loc="upper left")
        for ax in axes[:, col]:
            for a, b in spans:
                ax.axvspan(a, b, color="0.88", zorder=0)
            for tr in requests:
                ax.axvline(tr, color="gray", ls="-.", lw=0.8)
            ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
