"""The faster step reproduces the old one: every preset and variant, 2 s each, against the golden figures
that the code before the speed-up wrote (tests/golden_runs.py)."""

from __future__ import annotations

import numpy as np
import pytest

from golden_runs import CASES, GOLDEN, REL_TOL, record


@pytest.fixture(scope="module")
def golden() -> dict[str, np.ndarray]:
    with np.load(GOLDEN) as data:
        return dict(data)


def test_the_golden_file_has_every_case(golden: dict[str, np.ndarray]) -> None:
    assert {key.split("//")[0] for key in golden} == set(CASES)


@pytest.mark.parametrize("case", sorted(CASES))
def test_a_short_run_agrees_with_the_old_step(case: str, golden: dict[str, np.ndarray]) -> None:
    old = {key.split("//", 1)[1]: value for key, value in golden.items() if key.startswith(f"{case}//")}
    new = record(case)
    assert sorted(new) == sorted(old), "the log's fields changed"
    for key in sorted(new):
        field, figure = key.rsplit("/", 1)
        # every value within REL_TOL of its column's largest magnitude bounds what each figure may move
        scale, sumabs = old[f"{field}/scale"], old[f"{field}/sumabs"]
        tol = REL_TOL * {"rows": scale, "scale": scale, "sum": sumabs, "sumabs": sumabs,
                         "sumsq": 2 * scale * sumabs}[figure]
        a, b = new[key], old[key]
        assert a.shape == b.shape, f"{case}: {key} has shape {a.shape}, the old step's {b.shape}"
        bad = ~((np.abs(a - b) <= tol) | (np.isnan(a) & np.isnan(b)))
        assert not bad.any(), (f"{case}: {key} differs at {np.argwhere(bad)[:3].tolist()}: "
                               f"{a[bad][:3]} against {b[bad][:3]}")
