"""Human-readable lines and tables for run summaries (kept out of the CLI)."""

from __future__ import annotations

from typing import Any


def figure(s: dict[str, Any], key: str) -> Any:
    """A lockstep run's figure ``key``: the run's own, else its robot's (its port and limits)."""
    return s[key] if key in s else s["robot"].get(key)


def _settling(s: dict[str, Any]) -> str:
    """A step run's times into the ϖ-ball and ϖ/10, and the bound when the tracker has one; else nothing."""
    if "sliding_time_s" not in s:
        return ""
    def t(v: float | None) -> str:
        return "never" if v is None else f"{v:.3f} s"
    bound = f" (bound {t(s['sliding_time_bound_s'])})" if "sliding_time_bound_s" in s else ""
    return (f"step into {s['varpi_rad']:g} rad in {t(s['sliding_time_s'])}{bound}, into a tenth of it in "
            f"{t(s['varpi_tenth_time_s'])}; ")


def one_line(s: dict[str, Any]) -> str:
    """One line for one run."""
    state = "stable" if s["stable"] else f"UNSTABLE ({s['diverged']}) at {s['sim_time_s']:.3f} s"
    if s.get("topology") == "excite":
        rms = ", ".join(f"{v:.4f}" for v in s["tracking_rms_rad"])
        observer = ("" if s["observer"]["name"] == "none" else "observer rms error "
                    + ", ".join(f"{v:.3f}" for v in s["observer"]["rms_error_nm"]) + " N·m; ")
        return (f"{s['scenario']} [excitation] seed {s['seed']}: {state}; tracking rms {rms} rad; contact in "
                f"{s['contact_steps']} steps, torque limit in {s['robot']['torque_saturated_steps']}; {observer}"
                f"{_settling(s)}{s['sim_time_s']:.1f} s simulated in {s['wall_s']:.2f} s "
                f"({s['realtime_factor']:.0f}x real time)")
    passive = "passivity ok" if s["passivity_ok"] else "passivity VIOLATED"
    if s.get("topology") == "teleop":
        return f"{s['scenario']} [{s['variant']}] seed {s['seed']}: {state}, {passive}; " + teleop_line(s)
    return (f"{s['scenario']} [{s['variant']}] seed {s['seed']}: {state}, {passive}; "
            f"final error {s['final_error_m'] * 1e3:.2f} mm, rms {s['rms_error_m'] * 1e3:.1f} mm, "
            f"drift {s['final_drift_rad']:.4f} rad (max {s['max_drift_rad']:.4f}); "
            f"alpha_max {s['alpha_max']:.3g}, beta_max {s['beta_max']:.3g}; "
            f"{s['sim_time_s']:.1f} s simulated in {s['wall_s']:.2f} s ({s['realtime_factor']:.0f}x real time)")


def _rad(v: float | None) -> str:
    return "-" if v is None else f"{v:.4f}"


def teleop_line(s: dict[str, Any]) -> str:
    """A tele-operation run's figures (tdpa/teleop_report.py) in one line."""
    switches = ", ".join(f"{m['mode']} asked {m['t_req']:.2f} s, acked "
                         + ("-" if m["t_ack"] is None else f"{m['t_ack']:.2f} s")
                         for m in s["modes"] if m["t_req"] is not None)
    drift = [d for d in s.get("drift_after_rad", []) if d is not None]
    return (f"switches: {switches or 'none'}; rms teleop {_rad(s.get('teleop_rms_rad'))} rad, autonomous "
            f"{_rad(s.get('autonomous_rms_rad'))} rad, master follow {_rad(s.get('master_follow_rms_rad'))} rad; "
            f"switch error max {_rad(s.get('switch_error_max_rad'))} rad; drift after "
            f"{', '.join(f'{d:.4f}' for d in drift) or '-'} rad; {s['sim_time_s']:.1f} s simulated in "
            f"{s['wall_s']:.2f} s ({s['realtime_factor']:.0f}x real time)")


def faults_line(s: dict[str, Any]) -> str:
    """What a run's ``[[faults]]`` did to the sessions ("" without faults): the processes each node
    had, the robot's safe-mode entries and the cloud's robot losses."""
    f = s.get("faults")
    if not f:
        return ""
    sm, link = s["robot"]["safe_mode"], s["cloud"]["robot_link"]
    return (f"  faults: {len(f['applied'])} applied; robot processes {len(f['robot_processes'])}, cloud processes "
            f"{len(f['cloud_processes'])}; robot safe mode entered {sm['entered']}, exited {sm['exited']}"
            f"{' (safe at the end)' if sm['in_safe_mode_at_end'] else ''}; cloud lost the robot {link['lost']} "
            f"time(s){' (idle at the end)' if link['idle_at_end'] else ''}")


_ROWS = [
    ("stable", "stable", lambda v: "yes" if v else "NO"),
    ("passivity_ok", "passivity ok", lambda v: "yes" if v else "NO"),
    ("final_error_m", "final error [mm]", lambda v: f"{v * 1e3:.2f}"),
    ("rms_error_m", "rms error [mm]", lambda v: f"{v * 1e3:.1f}"),
    ("final_drift_rad", "final drift [rad]", lambda v: f"{v:.4f}"),
    ("max_drift_rad", "max drift [rad]", lambda v: f"{v:.4f}"),
    ("alpha_max", "alpha_max", lambda v: f"{v:.3g}"),
    ("beta_max", "beta_max", lambda v: f"{v:.3g}"),
    ("energy_obs_min_J", "min E_obs [J]", lambda v: f"{v:.3g}"),
    ("shortage_J", "shortage S1+S2 [J]", lambda v: f"{v:.3g}"),
    ("w1_cut_J", "W1 cut at w_max [J]", lambda v: f"{v:.3g}"),
    ("limiter_energy_min_J", "rate limiter min [J]", lambda v: f"{v:.3g}"),
    ("sim_time_s", "simulated [s]", lambda v: f"{v:.2f}"),
    ("realtime_factor", "real-time factor", lambda v: f"{v:.0f}x"),
]


def side_by_side(summaries: list[dict[str, Any]]) -> str:
    """A table, one column per run, for comparing variants."""
    head = ["", *(s["variant"] for s in summaries)]
    rows = [head] + [[label, *(fmt(figure(s, key)) for s in summaries)] for key, label, fmt in _ROWS]
    widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
    lines = ["  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths)))
             for r in rows]
    return "\n".join([f"{summaries[0]['scenario']} (seed {summaries[0]['seed']})", *lines])


def sweep_table(rows: list[dict[str, Any]]) -> str:
    """Mean in-plane MSE [m²] per network point (rows: RTT or preset) and variant (columns, with the
    scheme when there are several); 'unstable k/n' where seeds diverged."""
    from tdpa.sweep import aggregate, series

    agg = {(a["network"], a["variant"]): a for a in aggregate(rows)}
    variants = list(dict.fromkeys(series(r, rows) for r in rows))
    networks = list(dict.fromkeys(r["network"] for r in sorted(rows, key=lambda r: r["rtt_ms"])))
    head = ["RTT [ms] / preset", *variants]
    body = []
    for net in networks:
        cells = [net]
        for v in variants:
            a = agg.get((net, v))
            if a is None:
                cells.append("")
            elif a["stable"] < a["runs"]:
                cells.append(f"unstable {a['runs'] - a['stable']}/{a['runs']}")
            else:
                cells.append(f"{a['mse_mean']:.2e}" + ("" if a["passivity_ok"] == a["runs"] else " (!passive)"))
        body.append(cells)
    widths = [max(len(r[i]) for r in [head, *body]) for i in range(len(head))]
    return "\n".join("  ".join(c.rjust(w) for c, w in zip(r, widths)) for r in [head, *body])


def teleop_sweep_table(rows: list[dict[str, Any]]) -> str:
    """A row per tele-operation run: stable and passive, the switches asked, made and acknowledged, and the
    errors [rad]; then the autonomous RMS's spread over the networks (the loop is local: it should not move)."""
    head = ["network", "seed", "stable", "passive", "switches", "teleop rms", "auto rms", "follow rms",
            "switch err", "drift after"]
    body = [[r["network"], str(r["seed"]), "yes" if r["stable"] else "NO", "yes" if r["passivity_ok"] else "NO",
             f"{r['requests']}/{r['slave_switches']}/{r['acks']}", _rad(r["teleop_rms_rad"]),
             f"{r['autonomous_rms_rad']:.2e}" if r["autonomous_rms_rad"] is not None else "-",
             _rad(r["master_follow_rms_rad"]), _rad(r["switch_error_max_rad"]), _rad(r["drift_after_rad"])]
            for r in rows]
    widths = [max(len(r[i]) for r in [head, *body]) for i in range(len(head))]
    lines = ["  ".join(c.rjust(w) for c, w in zip(r, widths)) for r in [head, *body]]
    auto = [r["autonomous_rms_rad"] for r in rows if r["autonomous_rms_rad"]]
    if auto:
        lines.append(f"autonomous rms max/min over the runs: {max(auto) / min(auto):.3f} "
                     "(switches: asked/made by the slave/acknowledged)")
    return "\n".join(lines)


def baseline_table(rows: list[dict[str, Any]], scenario: str) -> str:
    """A markdown table per network of a tele-operation sweep's baselines (tdpa/baselines.py), each cell the
    range over the seeds; the free-motion torque variation is relative to computed torque's on the same
    network. Then each baseline's autonomous RMS, max over min across the networks."""
    def span(vals: list, fmt: str) -> str:
        vals = [v for v in vals if v is not None]
        if not vals:
            return "—"
        lo, hi = min(vals), max(vals)
        return fmt.format(lo) if fmt.format(lo) == fmt.format(hi) else f"{fmt.format(lo)}–{fmt.format(hi)}"

    head = ["baseline", "seeds", "stable, passive", "tele-op tracking RMS [rad]", "autonomous RMS [rad]",
            "torque tracking RMS, tele-op / autonomous [N·m]", "force replay", "funnel violations",
            "saturated steps", "limited steps ±0.5 s of a switch", "free motion: limited",
            "free motion: torque variation / CT's", "slave PC steps, tele-op / autonomous"]
    lines: list[str] = []
    networks = list(dict.fromkeys(r["network"] for r in rows))
    for net in networks:
        at = [r for r in rows if r["network"] == net]
        groups = {b: [r for r in at if r["baseline"] == b] for b in dict.fromkeys(r["baseline"] for r in at)}
        ct = [r["free_torque_tv_nm"] / r["free_steps"] for r in groups.get("computed-torque", []) if r["free_steps"]]
        ct_tv = sum(ct) / len(ct) if ct else None
        lines += [f"**{scenario}, network {net}**", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for b, rs in groups.items():
            tv = [r["free_torque_tv_nm"] / r["free_steps"] / ct_tv if ct_tv and r["free_steps"] else None for r in rs]
            ok = sum(bool(r["stable"]) for r in rs), sum(bool(r["passivity_ok"]) for r in rs)
            lines.append("| " + " | ".join([
                b, str(len(rs)), f"{ok[0]}/{len(rs)}, {ok[1]}/{len(rs)}",
                span([r["teleop_tracking_rms_rad"] for r in rs], "{:.4f}"),
                span([r["autonomous_rms_rad"] for r in rs], "{:.1e}"),
                span([r["torque_tracking_teleop_nm"] for r in rs], "{:.2f}") + " / "
                + span([r["torque_tracking_autonomous_nm"] for r in rs], "{:.2f}"),
                span([r["force_replay_ratio"] for r in rs], "{:.3f}"),
                span([r["funnel_violations"] for r in rs], "{:d}"),
                span([r["torque_saturated_steps"] for r in rs], "{:d}"),
                span([r["switch_limited_steps_max"] for r in rs], "{:d}"),
                span([100 * r["free_limited_frac"] if r["free_limited_frac"] is not None else None for r in rs],
                     "{:.1f} %"),
                span(tv, "{:.2f}"),
                span([r["pc_slave_teleop"] for r in rs], "{:d}") + " / " + span([r["pc_slave_autonomous"] for r in rs],
                                                                                  "{:d}")]) + " |")
        lines.append("")
    if len(networks) > 1:
        spread = []
        for b in dict.fromkeys(r["baseline"] for r in rows):
            means = []
            for net in networks:
                auto = [r["autonomous_rms_rad"] for r in rows if r["network"] == net and r["baseline"] == b
                        and r["autonomous_rms_rad"] is not None]
                if auto:
                    means.append(sum(auto) / len(auto))
            if means and min(means) > 0:
                spread.append(f"{b} {max(means) / min(means):.2f}")
        lines.append("Autonomous RMS, max over min of its per-network means: " + ", ".join(spread))
    return "\n".join(lines).rstrip()


def run_report(out, run: dict[str, Any]) -> str:
    """The report of a ``tdpa run``: the run's merged figures and each node's loop and link."""
    import json

    nodes = {n: json.loads((out / n / "summary.json").read_text()) for n in ("robot", "cloud", "operator", "netem")
             if (out / n / "summary.json").is_file()}
    lines = [f"{run['scenario']} [{run['variant']}] real run, {run['duration_s']:g} s, netem: {run['netem'] or 'none'}"
             + (f", interrupted by {run['interrupted']}" if run["interrupted"] else "")]
    if run.get("merged") and "modes" in run:  # tele-operation
        lines.append(f"  tele-operation: passivity {'ok' if run['passivity_ok'] else 'VIOLATED'}; " + teleop_line(
            {**run, "sim_time_s": run["duration_s"], "wall_s": run["duration_s"], "realtime_factor": 1.0}
        ).rsplit(";", 1)[0])
    elif run.get("merged"):
        lines.append(f"  tracking: final error {run['final_error_m'] * 1e3:.2f} mm, rms {run['rms_error_m'] * 1e3:.1f} mm, "
                     f"mse {run['mse_m2']:.3g} m2 (window t >= {run['evaluation_start_s']:g} s); "
                     f"passivity {'ok' if run['passivity_ok'] else 'VIOLATED'} (min margin {run['passivity_margin_min_J']:.3g} J)")
    else:
        lines.append(f"  tracking: not available ({run.get('reason')})")
    for name in ("robot", "cloud", "operator"):
        s = nodes.get(name)
        if not s:
            continue
        if "loop" not in s:  # the start-up summary of a node that did not end cleanly
            lines.append(f"  {name}: {s['ended']}")
            continue
        lp, pk = s["loop"], s["packets"]
        extra = ""
        if name == "robot":
            sm, cs = s["safe_mode"], s["command_success_rate"]
            extra = (f"; success {cs['overall']:.4f} (worst 100: {cs['worst_window']:.2f}); safe mode "
                     f"{sm['entered']}x (max latency {sm['max_latency_cycles']} cycles); "
                     f"rate limiter min {s.get('limiter_energy_min_J', 0.0):.3g} J; "
                     f"{'stable' if s['stable'] else 'UNSTABLE: ' + str(s['diverged'])}")
        rtt = s["rtt_ms"]
        lines.append(f"  {name}: {lp['cycles']} cycles, period error p50/p99/p99.9/max "
                     f"{lp['period_error_us']['p50']:.0f}/{lp['period_error_us']['p99']:.0f}/"
                     f"{lp['period_error_us']['p999']:.0f}/{lp['period_error_us']['max']:.0f} us, compute p99 "
                     f"{lp['compute_us']['p99']:.0f} us, missed {lp['missed_deadlines']} (max run "
                     f"{lp['max_consecutive_missed']}); sent {pk['sent']}, received {pk['received']}, lost ~{pk['lost_est']}, "
                     f"stale {pk['stale']}, hostile {pk['hostile']}; rtt p50 "
                     f"{rtt['p50'] if rtt['p50'] is None else round(rtt['p50'], 2)} ms; "
                     f"passivity {'ok' if s['passivity_ok'] else 'VIOLATED'}{extra}")
    if "netem" in nodes and "up" not in nodes["netem"]:
        lines.append(f"  netem: {nodes['netem']['ended']}")
    elif "netem" in nodes:
        n = nodes["netem"]
        for d in ("up", "down"):
            x = n[d]
            lines.append(f"  netem {d}: {x['in']} in, {x['out']} out, {x['dropped']} dropped; delay p50/p99/max "
                         f"{x['delay_ms']['p50']:.2f}/{x['delay_ms']['p99']:.2f}/{x['delay_ms']['max']:.2f} ms; "
                         f"release lateness p99 {x['release_lateness_us']['p99']:.0f} us")
    lines.append(f"  -> {out / 'summary.json'}")
    return "\n".join(lines)


def _joints(values: list[float]) -> str:
    return ", ".join(f"{v:.3f}" for v in values)


def identify_lines(r: dict[str, Any]) -> str:
    """``tdpa identify``'s report (tdpa/identify.py) in a few lines: per joint, the held-out normalised RMS errors."""
    lines = [f"{r['samples']} samples, {r['held_out']} held out; normalised RMS error per joint (held out):",
             f"  fuzzy (type-2)   {_joints(r['nrmse'])}",
             f"  type-1           {_joints(r['nrmse_type1'])}",
             f"  linear (c = 1)   {_joints(r['nrmse_linear'])}",
             f"  rigid body       {_joints(r['nrmse_rbd'])}",
             f"  diagonal         {_joints(r['nrmse_decentralized']['diag'])}",
             "  RGA              " + (_joints(r['nrmse_decentralized']['rga']) if r["rga"] is not None else
                                       f"not usable: {r['rga_fallback']}") + f" (cond(D) {r['D_condition']:.3g})",
             f"the model's M, C, D: {r['decentralize']} (asked {r['decentralize_asked']})",
             f"interval: covers {r['interval_coverage'] * 100:.1f} % of the held-out samples, mean width "
             f"{_joints(r['interval_width_mean_nm'])} N·m; clustering objective "
             f"{'monotone' if r['gk_objective_monotone'] else 'NOT monotone'}; crisp M, C, D, E in "
             f"{r['crisp_us_per_call']:.0f} µs a call"]
    for v in r["validation"]:
        lines.append(f"validation {v['source']}: fuzzy {_joints(v['nrmse'])}; rigid body {_joints(v['nrmse_rbd'])}")
    lines.append(f"wrote {r['model']} (sha256 {r['model_sha256'][:16]}) and {r['report']}")
    return "\n".join(lines)
