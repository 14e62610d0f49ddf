"""The run log: every step's signals in preallocated arrays, saved as ``log.npz``.

Open it with ``np.load("log.npz")`` (one array per field, first axis = step) or with pandas via
:func:`to_dataframe`. Shapes: ``n`` = joints, vectors of positions are world-frame (3,).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

# field -> per-step shape ("n" = joints). Units in the comments.
FIELDS: dict[str, tuple[int | str, ...]] = {
    "t": (),  # [s] simulation / node time
    "t_clock": (),  # [s] the host's monotonic clock (real runs; = t in lockstep), to merge node logs
    "q_r": ("n",), "dq_r": ("n",),  # robot [rad], [rad/s]
    "q_c": ("n",), "dq_c": ("n",),  # cloud virtual robot [rad], [rad/s]
    "q_rd": ("n",),  # robot position as last received by the cloud [rad]
    "tau_c": ("n",),  # torque computed by the cloud at this step [N·m]
    "tau_d": ("n",),  # torque as received by the robot (hold-last) [N·m]
    "tau_r": ("n",),  # torque after the robot PC, without gravity [N·m]
    "alpha": (), "beta": (),  # PC coefficients
    "E1_in": (), "E1_out": (), "E1_diss": (), "S1": (), "W1": (),  # robot port [J]
    "E2_in": (), "E2_out": (), "E2_diss": (), "S2": (), "W2": (),  # cloud port [J]
    "E_obs": (),  # observed channel energy, eq. 9 [J]
    "x_ref": (3,), "x_r": (3,), "x_c": (3,),  # reference, real and cloud tool position [m]
    "drift": (),  # |q_c - q_rd| [rad]
    "f_contact": (),  # normal contact force on the tool [N]
}


SCALARS: tuple[str, ...] = tuple(name for name, shape in FIELDS.items() if shape == ())


class RunLog:
    """Preallocated per-step arrays; ``save`` keeps the first ``steps`` rows.

    Write a vector with ``log.arrays[name][k] = value`` and all scalars of a step at once with
    ``log.scalars[k] = (...)`` in the order of :data:`SCALARS` (one store instead of fifteen: the
    lockstep loop is hot). ``log.arrays`` holds every field, scalars as views of ``log.scalars``.
    """

    def __init__(self, capacity: int, n_dof: int) -> None:
        self.capacity = capacity
        self.n_dof = n_dof
        self.scalars = np.full((capacity, len(SCALARS)), np.nan)
        self.arrays: dict[str, np.ndarray] = {}
        for name, shape in FIELDS.items():
            if shape == ():
                self.arrays[name] = self.scalars[:, SCALARS.index(name)]
            else:
                self.arrays[name] = np.full((capacity, *(n_dof if d == "n" else d for d in shape)), np.nan)
        self.steps = 0

    def save(self, path: Path) -> Path:
        """Write ``path`` (npz) with the recorded rows."""
        np.savez_compressed(path, **{k: v[: self.steps] for k, v in self.arrays.items()})
        return path


def load(path: str | Path) -> dict[str, np.ndarray]:
    """Read a ``log.npz`` into a dict of arrays."""
    with np.load(path) as data:
        return {k: data[k] for k in data.files}


def to_dataframe(path: str | Path):  # -> pandas.DataFrame; pandas is optional
    """One column per scalar, ``q_r_0``… for vectors. Needs pandas installed."""
    import pandas as pd

    cols: dict[str, np.ndarray] = {}
    for name, arr in load(path).items():
        if arr.ndim == 1:
            cols[name] = arr
        else:
            for i in range(arr.shape[1]):
                cols[f"{name}_{i}"] = arr[:, i]
    return pd.DataFrame(cols)
