"""The RDJ-DA bench URDF through Pinocchio: body inertias, pulley ratios, the actuator inertia of eq. 13, and
malformed benches."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rdja_description.bench import bench_actuator_inertia, read_rdja_bench
from rdja_description.params import urdf_path

URDF = urdf_path("rdja_bench.urdf")


def test_the_bench_holds_the_papers_bodies_and_ratios() -> None:
    b = read_rdja_bench(URDF)
    assert (pytest.approx(1.0e-2), pytest.approx(9.58e-5)) == (b.M_J0, b.M_I0)
    assert (pytest.approx(1.0e-4), pytest.approx(2.0e-4)) == (b.M_A01, b.M_A02)
    assert (b.r1, b.r2, b.N1, b.N2) == (0.5, 1.0, 60.0, 24.0)
    assert b.alpha == pytest.approx(2.0 / 3.0)


def test_pinocchio_actuator_inertia_is_eq_13() -> None:
    """Qᵀ M_q Q + diag(M_01, M_02) from the URDF equals diag(M_A1, M_A2) + Jᵀ M_J0 J + J_Iᵀ M_I0 J_I."""
    b = read_rdja_bench(URDF)
    M_01, M_02 = 5.1e-3, 7.6e-4
    M_A = bench_actuator_inertia(URDF, b.r1, b.r2, M_01, M_02)
    s = b.r1 + b.r2
    J = np.array([b.r1, b.r2]) / s                      # eq. 31
    J_I = np.array([b.r1 * b.r2, -b.r1 * b.r2]) / s     # eq. 32
    want = np.diag([b.M_A01 + M_01, b.M_A02 + M_02]) + b.M_J0 * np.outer(J, J) + b.M_I0 * np.outer(J_I, J_I)
    np.testing.assert_allclose(M_A, want, rtol=1e-12)
    assert np.allclose(M_A, M_A.T) and np.all(np.linalg.eigvalsh(M_A) > 0.0)


def _variant(tmp_path: Path, old: str, new: str) -> Path:
    text = URDF.read_text()
    assert old in text
    path = tmp_path / "bench.urdf"
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.mark.parametrize(("old", "new", "needle"), [
    ("<pulleyRatio>0.5</pulleyRatio>", "", "transmission 'pulley_loop': missing <pulleyRatio>"),
    ("<pulleyRatio>1.0</pulleyRatio>", "<pulleyRatio>one</pulleyRatio>", "<pulleyRatio> is not a number"),
    ("<mechanicalReduction>60</mechanicalReduction>", "<mechanicalReduction>-60</mechanicalReduction>",
     "<mechanicalReduction> must be finite and > 0"),
    ('<joint name="pulley_I" type="revolute">', '<joint name="pulley_J" type="revolute">',
     "no joint named 'pulley_I'"),
    ('<parent link="base_link"/>\n    <child link="output_link"/>',
     '<parent link="pulley_A1"/>\n    <child link="output_link"/>', "dynamically coupled"),
])
def test_malformed_benches_are_refused(tmp_path: Path, old: str, new: str, needle: str) -> None:
    with pytest.raises(ValueError, match=None) as err:
        read_rdja_bench(_variant(tmp_path, old, new))
    assert needle in str(err.value)
