"""Short runs of every preset and variant, kept as golden figures that a faster step must reproduce.

Each case is a 2 s lockstep run. Its golden figures, per logged field (shape (rows, width)): every
``STRIDE``-th row and the last one, and over all rows each column's sum and sum of squares. Written by
the code before the issue-17 speed-up (commit f9635e4), with
``python -m tests.golden_runs tests/golden/short_runs.npz``; ``tests/test_golden.py`` compares.
A value agrees when it is within ``REL_TOL`` of its column's largest magnitude in the run.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from common.config.load import load_scenario
from tdpa.lockstep import simulate

REL_TOL = 1e-9
STRIDE = 100
GOLDEN = Path(__file__).parent / "golden" / "short_runs.npz"
_SHORT = ["scenario.duration_s=2", "scenario.evaluation_start_s=0"]
_VARIANTS = ("no-tdpa", "baseline", "modified")
_TELEOP = ("planar-teleop", "planar-teleop-wall", "planar-teleop-sharp", "fr3-teleop")

# name -> (preset, variant, overrides)
CASES: dict[str, tuple[str, str | None, list[str]]] = {
    **{f"{p}/{v}": (p, v, []) for p in ("fr3-circle", "planar-fig5", "planar-sharp") for v in _VARIANTS},
    **{f"{p}/wave/{v}": (p, v, ["tdpa.scheme=wave"]) for p in ("fr3-circle", "planar-fig5") for v in _VARIANTS},
    **{f"{p}/{v}": (p, v, []) for p in _TELEOP for v in ("no-tdpa", "modified")},
    **{f"{p}/nftsm": (p, None, ["teleop.tracker.name=nftsm", "observer.name=disturbance",
                                      "teleop.replay_torque=none"]) for p in _TELEOP},
    **{p: (p, None, []) for p in ("fr3-excite", "planar-excite", "master-excite")},
}


def record(case: str, more: list[str] = ()) -> dict[str, np.ndarray]:
    """The golden figures of one case (``more``: further overrides): ``FIELD/rows``, ``/scale``, ``/sum``,
    ``/sumabs``, ``/sumsq`` for every logged field."""
    preset, variant, overrides = CASES[case]
    arrays = simulate(load_scenario(preset, variant=variant, overrides=[*_SHORT, *overrides, *more])).arrays
    out = {}
    for key, col in arrays.items():
        col = np.asarray(col, dtype=float).reshape(len(col), -1)
        picks = sorted({*range(0, len(col), STRIDE), len(col) - 1})
        out[f"{key}/rows"] = col[picks]
        out[f"{key}/sum"] = np.nansum(col, axis=0)
        out[f"{key}/sumabs"] = np.nansum(np.abs(col), axis=0)
        out[f"{key}/sumsq"] = np.nansum(col * col, axis=0)
        out[f"{key}/scale"] = np.nanmax(np.abs(col), axis=0, initial=0.0)
    return out


def disagreements(new: dict[str, np.ndarray], old: dict[str, np.ndarray]) -> list[str]:
    """Every figure of ``new`` that is not within ``REL_TOL`` of ``old``'s (both as :func:`record` gives them),
    with where and by how much; a changed set of fields is one entry."""
    if sorted(new) != sorted(old):
        return [f"the log's fields changed: {sorted(set(new) ^ set(old))}"]
    out = []
    for key in sorted(new):
        field, figure = key.rsplit("/", 1)
        # every value within REL_TOL of its column's largest magnitude bounds what each figure may move
        scale, sumabs = old[f"{field}/scale"], old[f"{field}/sumabs"]
        tol = REL_TOL * {"rows": scale, "scale": scale, "sum": sumabs, "sumabs": sumabs,
                         "sumsq": 2 * scale * sumabs}[figure]
        a, b = new[key], old[key]
        if a.shape != b.shape:
            out.append(f"{key} has shape {a.shape}, the old step's {b.shape}")
            continue
        bad = ~((np.abs(a - b) <= tol) | (np.isnan(a) & np.isnan(b)))
        if bad.any():
            out.append(f"{key} differs at {np.argwhere(bad)[:3].tolist()}: {a[bad][:3]} against {b[bad][:3]}")
    return out


def main(path: str) -> None:
    figures = {f"{case}//{key}": value for case in CASES for key, value in record(case).items()}
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **figures)
    print(f"{len(CASES)} cases, wrote {path}")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else str(GOLDEN))
