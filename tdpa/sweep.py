"""Sweeps: every (rtt, variant, seed) of a scenario in lockstep, in parallel processes.

Each run sets the one-way delay of both directions to rtt/2 and keeps the scenario's relative jitter
(jitter/delay of the uplink; fr3-circle: 5 %). Rows carry the run's summary figures.
"""

from __future__ import annotations

import csv
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from common.config import load_scenario
from common.summary import write_summary

COLUMNS = ["rtt_ms", "variant", "scheme", "seed", "mse_m2", "mse_3d_m2", "rms_error_m", "final_error_m",
           "alpha_max", "beta_max", "max_drift_rad", "final_drift_rad", "stable", "passivity_ok", "diverged",
           "sim_time_s", "realtime_factor", "contact_force_mean_N", "contact_fraction", "on_surface_fraction",
           "pc_robot_active_frac", "pc_cloud_active_frac", "torque_saturated_steps",
           "torque_rate_limited_steps", "velocity_limited_steps", "shortage_J", "energy_obs_min_J"]


@dataclass(frozen=True)
class RunSpec:
    scenario: str
    rtt_ms: float
    variant: str
    seed: int
    overrides: tuple[str, ...] = ()

    @property
    def name(self) -> str:
        return f"rtt{self.rtt_ms:g}-{self.variant}-seed{self.seed}"


def network_overrides(scenario: str, rtt_ms: float, base: tuple[str, ...] = ()) -> list[str]:
    """``--set`` overrides that put ``rtt_ms`` on the link, split evenly, with the scenario's relative jitter."""
    sc = load_scenario(scenario, overrides=list(base))
    up = sc.netem.up
    ratio = up.jitter_ms / up.delay_ms if up.delay_ms > 0 else 0.0
    one_way = rtt_ms / 2.0
    return [f"netem.{d}.{k}={v!r}" for d in ("up", "down")
            for k, v in (("delay_ms", one_way), ("jitter_ms", one_way * ratio))]


def run_one(spec: RunSpec, runs_dir: Path | None = None) -> dict[str, Any]:
    """Simulate one run and return its sweep row (module level: it runs in worker processes)."""
    from tdpa.lockstep import simulate

    overrides = [*spec.overrides, *network_overrides(spec.scenario, spec.rtt_ms, spec.overrides)]
    sc = load_scenario(spec.scenario, variant=spec.variant, overrides=overrides, seed=spec.seed)
    out = runs_dir / spec.name if runs_dir is not None else None
    s = simulate(sc, out_dir=out).summary
    steps = max(s["steps"], 1)
    row = {k: s.get(k) for k in COLUMNS}
    row.update(rtt_ms=spec.rtt_ms, variant=spec.variant, scheme=sc.tdpa.scheme, seed=spec.seed,
               pc_robot_active_frac=s["pc_active_steps"]["robot"] / steps,
               pc_cloud_active_frac=s["pc_active_steps"]["cloud"] / steps)
    return row


def sweep(specs: list[RunSpec], *, jobs: int, runs_dir: Path | None = None,
          on_done: Callable[[dict[str, Any]], None] | None = None) -> list[dict[str, Any]]:
    """Run every spec on ``jobs`` processes; rows come back sorted by (rtt, variant, seed)."""
    rows = []
    if jobs <= 1:
        for spec in specs:
            rows.append(run_one(spec, runs_dir))
            if on_done:
                on_done(rows[-1])
    else:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futures = [pool.submit(run_one, spec, runs_dir) for spec in specs]
            for fut in as_completed(futures):
                rows.append(fut.result())
                if on_done:
                    on_done(rows[-1])
    order = {v: i for i, v in enumerate(dict.fromkeys(s.variant for s in specs))}
    return sorted(rows, key=lambda r: (r["rtt_ms"], order[r["variant"]], r["seed"]))


def write_rows(out: Path, rows: list[dict[str, Any]], meta: dict[str, Any]) -> list[Path]:
    """``sweep.csv`` and ``sweep.json`` (the latter with the sweep's parameters)."""
    out.mkdir(parents=True, exist_ok=True)
    with (out / "sweep.csv").open("w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows(rows)
    write_summary(out / "sweep.json", {**meta, "rows": rows})
    return [out / "sweep.csv", out / "sweep.json"]


def aggregate(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per (rtt, variant): mean/min/max MSE over the stable seeds, and how many seeds were stable/passive."""
    groups: dict[tuple[float, str], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["rtt_ms"], r["variant"]), []).append(r)
    out = []
    for (rtt, variant), rs in groups.items():
        ok = [r for r in rs if r["stable"] and r["mse_m2"] is not None]
        mse = [r["mse_m2"] for r in ok]
        out.append({"rtt_ms": rtt, "variant": variant, "runs": len(rs), "stable": len(ok),
                    "passivity_ok": sum(bool(r["passivity_ok"]) for r in rs),
                    "mse_mean": sum(mse) / len(mse) if mse else None,
                    "mse_min": min(mse) if mse else None, "mse_max": max(mse) if mse else None,
                    "alpha_max": max(r["alpha_max"] for r in rs), "beta_max": max(r["beta_max"] for r in rs),
                    "max_drift_rad": max(r["max_drift_rad"] for r in rs),
                    "pc_robot_active_frac": sum(r["pc_robot_active_frac"] for r in rs) / len(rs),
                    "pc_cloud_active_frac": sum(r["pc_cloud_active_frac"] for r in rs) / len(rs),
                    "contact_fraction": sum(r["contact_fraction"] for r in ok) / len(ok) if ok else None,
                    "on_surface_fraction": (sum(r["on_surface_fraction"] for r in ok) / len(ok)
                                            if ok and ok[0]["on_surface_fraction"] is not None else None),
                    "sim_time_s_min": min(r["sim_time_s"] for r in rs)})
    return out
