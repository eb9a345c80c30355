"""``gtawid rga --phi`` of any size, with optional row and column names.

Oracle: numpy, independently of gtawid: Bristol's relative gain array of a square Phi is
``Phi * inv(Phi).T`` (elementwise product); of a non-square one, ``Phi * pinv(Phi).T`` with
the pseudo-inverse written in closed form (``Phi' (Phi Phi')^-1`` wide, ``(Phi'Phi)^-1 Phi'``
tall), and small non-square cases worked by hand.
The pairing of a diagonally dominant 3x3 matrix is read off by hand (the diagonal).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from numpy.testing import assert_allclose

from helpers import assert_user_error, run

PHI3 = np.array([[1.0, 0.2, -0.1], [0.3, 2.0, 0.4], [-0.6, 0.5, 3.0]])


def text(phi: np.ndarray) -> str:
    return ";".join(",".join(repr(float(v)) for v in row) for row in phi)


def rga_json(*args: str) -> dict:
    result = run("rga", *args, "--format", "json")
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)


def test_3x3_equals_numpy_phi_times_inverse_transposed():
    d = rga_json("--phi", text(PHI3), "--inputs", "a,b,c", "--outputs", "x,y,z")
    assert_allclose(d["rga"], PHI3 * np.linalg.inv(PHI3).T, rtol=1e-12)
    assert_allclose(d["static_gain"], PHI3)
    assert d["inputs"] == ["a", "b", "c"] and d["outputs"] == ["x", "y", "z"]
    assert d["pairing"] == {"x": "a", "y": "b", "z": "c"}
    assert_allclose(np.sum(d["rga"], axis=0), 1.0, rtol=1e-12)


def test_default_names_and_a_4x4():
    phi = np.diag([1.0, 2.0, 3.0, 4.0]) + 0.1 * np.arange(16.0).reshape(4, 4) / 16
    d = rga_json("--phi", text(phi))
    assert d["inputs"] == ["u1", "u2", "u3", "u4"]
    assert d["outputs"] == ["y1", "y2", "y3", "y4"]
    assert_allclose(d["rga"], phi * np.linalg.inv(phi).T, rtol=1e-12)


@pytest.mark.parametrize("shape", [(2, 3), (3, 2)])
def test_non_square_uses_the_pseudo_inverse(shape):
    """The pseudo-inverse in closed form (numpy's solve, not pinv): Phi' (Phi Phi')^-1
    for the wide Phi (full row rank; Lambda's rows sum to 1), (Phi'Phi)^-1 Phi' for the
    tall one (full column rank; its columns sum to 1), to 1e-10."""
    phi = np.arange(1.0, 7.0).reshape(shape) + 3 * np.eye(*shape)
    d = rga_json("--phi", text(phi))
    wide = shape[0] < shape[1]
    pinv = phi.T @ np.linalg.inv(phi @ phi.T) if wide else np.linalg.inv(phi.T @ phi) @ phi.T
    assert_allclose(d["rga"], phi * pinv.T, rtol=1e-10)
    assert_allclose(np.sum(d["rga"], axis=1 if wide else 0), 1.0, rtol=1e-10)
    assert d["pseudo_inverse"] is True


@pytest.mark.parametrize("phi, want", [
    # pinv([[1, 0, 0], [0, 2, 0]]) = [[1, 0], [0, 1/2], [0, 0]]: Lambda by hand
    ([[1.0, 0.0, 0.0], [0.0, 2.0, 0.0]], [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]),
    # Phi Phi' = [[2, 1], [1, 2]], (Phi Phi')^-1 Phi = [[2, 1, -1], [-1, 1, 2]] / 3
    ([[1.0, 1.0, 0.0], [0.0, 1.0, 1.0]], [[2 / 3, 1 / 3, 0.0], [0.0, 1 / 3, 2 / 3]]),
    # its transpose: Lambda transposed
    ([[1.0, 0.0], [1.0, 1.0], [0.0, 1.0]], [[2 / 3, 0.0], [1 / 3, 1 / 3], [0.0, 2 / 3]]),
])
def test_non_square_by_hand(phi, want):
    """Relative gain arrays of non-square Phi worked by hand (the algebra in the
    parameters), to 1e-12."""
    d = rga_json("--phi", text(np.array(phi)))
    assert_allclose(d["rga"], want, atol=1e-12)
    assert d["pseudo_inverse"] is True


def test_the_paper_2x2_keeps_the_paper_names():
    d = rga_json("--phi", "0.0984,-0.3845;0.4060,4.17")
    assert d["inputs"] == ["current", "arc_length"]
    assert d["outputs"] == ["depression", "width"]


@pytest.mark.parametrize("args, fragment", [
    (("--phi", text(PHI3), "--inputs", "a,b"),
     "--inputs must give 3 distinct names, one per column of --phi; got ['a', 'b']"),
    (("--phi", text(PHI3), "--outputs", "x,x,z"), "--outputs must give 3 distinct names"),
    (("--inputs", "a,b"), "--inputs and --outputs name the rows and columns of --phi"),
    (("--phi", "1,2;3"), "--phi must be rows of equally many numbers"),
])
def test_bad_names_and_matrices_are_one_line(args, fragment):
    assert_user_error(run("rga", *args), fragment)
