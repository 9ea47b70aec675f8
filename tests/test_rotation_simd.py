"""The vectorised rotation kernels against the per-row reference path (imuflow.set_simd).

Every level the CPU offers is compared with ``"scalar"`` (the reference) on random rotations,
gimbal-locked rows of both kinds, tiny and huge norms and a length that leaves a partial block
of 4, for all 24 Euler sequence names; and against scipy.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator

import numpy as np
import pytest
from scipy.spatial.transform import Rotation as R

import imuflow
from imuflow import rotation as rot

SEQS = [
    s
    for base in ["xyz", "xzy", "yxz", "yzx", "zxy", "zyx", "xyx", "xzx", "yxy", "yzy", "zxz", "zyz"]
    for s in (base, base.upper())
]
LEVELS = ["baseline", "avx2", "avx512"]


@pytest.fixture
def restore_level() -> Iterator[None]:
    before = imuflow.simd_level()[0]
    yield
    imuflow.set_simd(before)


def awkward(seq: str) -> np.ndarray:
    rng = np.random.default_rng(22)
    q = rng.normal(size=(4099, 4))
    proper = seq[0].lower() == seq[2].lower()
    mids = [0.0, np.pi] if proper else [np.pi / 2, -np.pi / 2]
    for k, m in enumerate(mids):
        q[10 + k] = rot.from_euler(seq, [0.3, m, -1.2])
        q[20 + k] = rot.from_euler(seq, [0.3, m + 1e-8, -1.2])
    q[30] = [1e-200, 3e-200, 0.0, -1e-201]
    q[31] = [1e200, 3e200, 0.0, -1e201]
    q[32] = [0.0, 0.0, 0.0, 1.0]
    return q


def same_angles(a: np.ndarray, b: np.ndarray) -> bool:
    d = np.abs(a - b)
    return bool(np.all((d <= 1e-13) | (np.abs(d - 2 * np.pi) <= 1e-13)))


@pytest.mark.parametrize("level", LEVELS)
@pytest.mark.parametrize("seq", SEQS)
def test_to_euler_every_level_matches_the_reference(seq: str, level: str, restore_level: None) -> None:
    q = awkward(seq)
    imuflow.set_simd("scalar")
    with warnings.catch_warnings(record=True) as ref_warnings:
        warnings.simplefilter("always")
        want = rot.to_euler(q, seq)
    got_level = imuflow.set_simd(level)
    if got_level != level:
        pytest.skip(f"this CPU offers {imuflow.simd_level()[1]}, not {level}")
    with warnings.catch_warnings(record=True) as got_warnings:
        warnings.simplefilter("always")
        got = rot.to_euler(q, seq)
    # The same count of gimbal-locked rows (at least the 4 placed ones).
    assert [str(w.message) for w in got_warnings] == [str(w.message) for w in ref_warnings]
    assert int(str(got_warnings[0].message).split()[4]) >= 4
    assert same_angles(got, want)
    unit = rot.normalize(q)  # NumPy's norm overflows on the 1e200 row
    scipy = R.from_quat(unit, scalar_first=True).as_euler(seq)
    ok = np.ones(len(q), bool)
    # Gimbal lock (1e-8 is within the 1e-7 tolerance): scipy splits the first and third angle
    # with other rounding there.
    ok[[10, 11, 20, 21]] = False
    assert same_angles(got[ok], scipy[ok]) or np.abs(got[ok] - scipy[ok]).max() < 1e-9


def test_to_euler_bad_rows_behave_alike_on_every_path(restore_level: None) -> None:
    q = np.tile([1.0, 0.0, 0.0, 0.0], (9, 1))
    q[4] = np.nan
    for level in ["scalar", "auto"]:
        imuflow.set_simd(level)
        a = rot.to_euler(q)
        assert np.isnan(a[4]).all() and np.isfinite(np.delete(a, 4, axis=0)).all()
        q0 = q.copy()
        q0[4] = 0.0
        with pytest.raises(imuflow.errors.ImuflowError, match="q"):
            rot.to_euler(q0)
