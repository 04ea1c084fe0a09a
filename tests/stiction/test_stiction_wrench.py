"""Rigid transforms, adjoint identities and wrench transforms (stages.stiction.wrench)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pipeline.errors import InputError
from stages.stiction.wrench import (
    adjoint,
    adjoint_inverse,
    invert_transform,
    make_transform,
    skew,
    transform_wrenches,
    validate_transform,
    wrench,
)


def _random_transform(rng: np.random.Generator) -> np.ndarray:
    return make_transform(Rotation.random(random_state=rng).as_matrix(), rng.uniform(-1.0, 1.0, 3))


def test_skew_is_the_cross_product() -> None:
    rng = np.random.default_rng(1)
    p, x = rng.standard_normal(3), rng.standard_normal(3)
    assert np.allclose(skew(p) @ x, np.cross(p, x))
    assert np.allclose(skew(p), -skew(p).T)


def test_adjoint_of_a_product_is_the_product_of_adjoints() -> None:
    rng = np.random.default_rng(2)
    for _ in range(5):
        g1, g2 = _random_transform(rng), _random_transform(rng)
        assert np.allclose(adjoint(g1 @ g2), adjoint(g1) @ adjoint(g2), atol=1e-12)


def test_adjoint_of_the_inverse_is_the_inverse_adjoint() -> None:
    rng = np.random.default_rng(3)
    g = _random_transform(rng)
    assert np.allclose(invert_transform(g) @ g, np.eye(4), atol=1e-12)
    assert np.allclose(adjoint(invert_transform(g)), np.linalg.inv(adjoint(g)), atol=1e-10)
    assert np.allclose(adjoint_inverse(g), np.linalg.inv(adjoint(g)), atol=1e-10)


def test_power_is_conserved_between_frames() -> None:
    """V_b = Ad_{g_ab} V_a and W_a = Ad_{g_ab}^T W_b give V_a . W_a == V_b . W_b."""
    rng = np.random.default_rng(4)
    g_ab = _random_transform(rng)
    twist_a = rng.standard_normal(6)
    wrench_b = rng.standard_normal(6)
    twist_b = adjoint(g_ab) @ twist_a
    wrench_a = transform_wrenches(g_ab, wrench_b)
    assert twist_a @ wrench_a == pytest.approx(twist_b @ wrench_b, rel=1e-12)


def test_pure_force_at_an_offset_gains_the_lever_torque() -> None:
    """10 N up at the COM, seen from a frame 0.2 m along +x: torque (-0.2, 0, 0) x (0, 0, 10) = (0, 2, 0) N m."""
    g = make_transform(np.eye(3), [0.2, 0.0, 0.0])
    w = transform_wrenches(g, wrench([0.0, 0.0, 10.0]))
    assert np.allclose(w, [0.0, 0.0, 10.0, 0.0, 2.0, 0.0])
    rot = Rotation.from_euler("z", 90, degrees=True).as_matrix()  # grasp x axis = world y
    w = transform_wrenches(make_transform(rot, [0.2, 0.0, 0.0]), wrench([0.0, 0.0, 10.0]))
    assert np.allclose(w, [0.0, 0.0, 10.0, 2.0, 0.0, 0.0])  # R^T (0, 2, 0)


@pytest.mark.parametrize(("matrix", "message"), [
    (np.eye(3), "4x4"),
    (np.diag([1.0, 1.0, -1.0, 1.0]), "reflection"),
    (np.diag([2.0, 1.0, 1.0, 1.0]), "orthonormal"),
    (np.vstack([np.eye(4)[:3], [0.0, 0.0, 1.0, 1.0]]), "last row"),
    (np.full((4, 4), np.nan), "non-finite"),
])
def test_non_rigid_transforms_are_rejected_with_the_reason(matrix: np.ndarray, message: str) -> None:
    with pytest.raises(InputError, match=message) as err:
        validate_transform(matrix, "grasp pose")
    assert "grasp pose" in str(err.value)


def test_non_finite_wrenches_are_rejected() -> None:
    with pytest.raises(InputError, match="finite"):
        transform_wrenches(np.eye(4), [np.inf, 0, 0, 0, 0, 0])
