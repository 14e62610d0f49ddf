"""``tdpa bench soak``: one long real run, every process's resident memory sampled while it goes on.

It runs ``tdpa run fr3-circle`` (robot, cloud and the shim as OS processes) for ``duration`` seconds
and reads each process's resident set size (``VmRSS`` of /proc/PID/status) every ``sample_s``
seconds; the nodes' pids come from the summaries they write at their start. It then checks what a
run of any length must keep: every cycle's row on disk (the summary's cycle count equals the log's
rows), percentiles over every cycle (the histograms counted them all), and memory flat after the
first minute. Writes OUT/soak.json and OUT/soak.png (the memory curves).
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

NODES = ("robot", "cloud", "netem")
FLAT_AFTER_S = 60.0  # memory is judged flat from here on
FLAT_MB = 20.0  # the most a process may grow after FLAT_AFTER_S [MB]


def rss_mb(pid: int) -> float | None:
    """The resident set size of process ``pid`` [MB], None once it is gone."""
    try:
        with open(f"/proc/{pid}/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except (OSError, ValueError):
        return None
    return None


def _pid(folder: Path) -> int | None:
    try:
        pid = json.loads((folder / "summary.json").read_text(encoding="utf-8")).get("pid")
    except (OSError, ValueError):
        return None
    return pid if isinstance(pid, int) and pid > 1 else None


def soak(duration: float, out: Path, *, sample_s: float = 10.0, netem: str = "delay 20ms 2ms loss 1%",
         base_port: int = 47400) -> dict[str, Any]:
    """Run and sample (module doc); returns the figures written to OUT/soak.json."""
    from common.errors import EnvironmentFailure
    from common.runtime.runlog import rows_of

    out.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "-m", "tdpa", "run", "fr3-circle", "--duration", str(duration), "--netem", netem,
           "--base-port", str(base_port), "--out", str(out / "run"), "--quiet"]
    with (out / "run.out").open("w") as log:
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)
        pids: dict[str, int] = {"launcher": proc.pid}
        samples: list[dict[str, Any]] = []
        t0 = time.monotonic()
        next_sample = 0.0
        while proc.poll() is None:
            now = time.monotonic() - t0
            if now >= next_sample:
                for node in NODES:
                    if node not in pids and (pid := _pid(out / "run" / node)) is not None:
                        pids[node] = pid
                samples.append({"t_s": now, **{node: rss_mb(pid) for node, pid in pids.items()}})
                next_sample += sample_s
            time.sleep(min(0.5, max(0.0, next_sample - (time.monotonic() - t0))))
    try:
        summaries = {node: json.loads((out / "run" / node / "summary.json").read_text()) for node in NODES}
    except (OSError, ValueError):
        lines = (out / "run.out").read_text(errors="replace").strip().splitlines()
        raise EnvironmentFailure(f"the soak's tdpa run left no summaries (exit code {proc.returncode}): "
                                 f"{lines[-1] if lines else 'no output'} (all of it in {out / 'run.out'})") from None
    memory = {}
    for node in ("launcher", *NODES):
        series = [(s["t_s"], s[node]) for s in samples if s.get(node) is not None]
        later = [mb for t, mb in series if t >= FLAT_AFTER_S]
        flat = {"min_mb": min(later), "max_mb": max(later), "growth_mb": max(later) - min(later)} if later else None
        memory[node] = {"first_mb": series[0][1] if series else None,
                        "max_mb": max(mb for _, mb in series) if series else None, "after_first_minute": flat}
    robot, cloud = summaries["robot"], summaries["cloud"]
    rows = {"robot": rows_of(out / "run" / "robot"), "cloud": rows_of(out / "run" / "cloud")}
    checks = {
        "robot_rows_equal_cycles": rows["robot"] == robot["cycles"] == robot["log"]["rows"],
        "cloud_rows_equal_session_cycles": rows["cloud"] == cloud["session_cycles"] == cloud["log"]["rows"],
        "percentiles_over_every_cycle": all(s["loop"]["compute_us"]["samples"] == s["cycles"] for s in (robot, cloud)),
        "memory_flat_after_the_first_minute": all(m["after_first_minute"] is not None
                                                  and m["after_first_minute"]["growth_mb"] <= FLAT_MB
                                                  for n, m in memory.items() if n in NODES),
        "clean_end": proc.returncode == 0 and robot["ended"] == "duration",
    }
    result = {"duration_s": duration, "netem": netem, "sample_s": sample_s, "exit_code": proc.returncode,
              "rows": rows, "cycles": {"robot": robot["cycles"], "cloud": cloud["session_cycles"]},
              "loop": {"robot": robot["loop"], "cloud": cloud["loop"]}, "memory": memory, "checks": checks,
              "samples": samples}
    (out / "soak.json").write_text(json.dumps(result, indent=2) + "\n")
    _figure(samples, out / "soak.png")
    return result


def _figure(samples: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 4))
    for node in ("launcher", *NODES):
        series = [(s["t_s"] / 60.0, s[node]) for s in samples if s.get(node) is not None]
        if series:
            ax.plot(*zip(*series), label=node)
    ax.axvline(FLAT_AFTER_S / 60.0, color="k", ls=":", lw=0.8)
    ax.set_xlabel("time [min]")
    ax.set_ylabel("resident memory [MB]")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def report(result: dict[str, Any], out: Path) -> str:
    """The soak's lines: memory per process, rows against cycles, the checks."""
    lines = [f"soak: {result['duration_s']:g} s of fr3-circle through the shim ({result['netem']}), "
             f"memory sampled every {result['sample_s']:g} s"]
    for node, m in result["memory"].items():
        later = m["after_first_minute"]
        tail = (f"after the first minute {later['min_mb']:.1f}-{later['max_mb']:.1f} MB "
                f"(growth {later['growth_mb']:.1f} MB)" if later else "no sample after the first minute")
        first = f"{m['first_mb']:.1f}" if m["first_mb"] is not None else "—"
        lines.append(f"  {node:8s} first {first} MB, {tail}")
    lines.append(f"  rows on disk: robot {result['rows']['robot']} (cycles {result['cycles']['robot']}), "
                 f"cloud {result['rows']['cloud']} (session cycles {result['cycles']['cloud']})")
    for node, loop in result["loop"].items():
        lines.append(f"  {node} loop over {loop['cycles']} cycles: period error p99 "
                     f"{loop['period_error_us']['p99']:.0f} us, compute p99 {loop['compute_us']['p99']:.0f} us, "
                     f"missed {loop['missed_deadlines']}")
    lines += [f"  {'ok  ' if ok else 'FAIL'} {name}" for name, ok in result["checks"].items()]
    lines.append(f"-> {out / 'soak.json'}, {out / 'soak.png'}")
    return "\n".join(lines)
