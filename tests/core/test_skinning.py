"""Linear blend skinning with optional joint rotations (core/skinning.py)."""
import numpy as np
import scipy.sparse

from core import quaternion, skinning
from core.character import Character, Rig, Setup


def _identity(count):
    """(count, 4) identity rotations (0, 0, 0, 1)."""
    q = np.zeros((count, 4))
    q[:, 3] = 1.0
    return q


def _bar():
    """A strip of 6 vertices along X weighted between two joints."""
    x = np.linspace(0.0, 1.0, 6)
    v = np.column_stack([x, np.zeros(6), np.zeros(6)])
    f = np.array([[0, 1, 2], [2, 3, 4], [3, 4, 5]])
    rig = Rig.from_positions(["a", "b"], [-1, 0], [[0.0, 0, 0], [1.0, 0, 0]])
    w = scipy.sparse.csr_matrix(np.column_stack([1 - x, x]))
    return Character("bar", v, f, rig, w, Setup("s", ()))


def test_rotations_none_or_identity_is_the_translation_path():
    c = _bar()
    p = c.rig.rest_positions + [[0.0, 0.1, 0.0], [0.0, 0.2, 0.0]]
    a = skinning.skin(c, p)
    np.testing.assert_array_equal(a, skinning.skin(c, p, _identity(2)))
    np.testing.assert_allclose(a, c.vertices + c.weights @ (p - c.rig.rest_positions))


def test_rotations_match_general_lbs_and_turn_about_the_joint():
    c = _bar()
    q = _identity(2)
    q[1] = quaternion.from_axis_angle([0, 0, 1], np.pi / 2)
    p = c.rig.rest_positions.copy()
    a = skinning.skin(c, p, q)
    b = skinning.skin_matrices(c, skinning.pose_matrices(c.rig.rest_positions, p, q))
    np.testing.assert_allclose(a, b, atol=1e-12)
    # vertex 0 is all joint a (still), vertex 5 sits on joint b (turning about itself: still);
    # vertex 3 (x = 0.6, weight 0.6 on b): b carries it to (1, -0.4, 0), a leaves it put.
    np.testing.assert_allclose(a[[0, 5]], c.vertices[[0, 5]], atol=1e-12)
    np.testing.assert_allclose(a[3], [0.4 * 0.6 + 0.6 * 1.0, 0.6 * -0.4, 0], atol=1e-12)


def test_quaternion_matrix_is_a_rotation():
    q = quaternion.from_axis_angle([1, 2, 3], 0.7)
    m = quaternion.to_matrix(q)
    np.testing.assert_allclose(m @ m.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(m), 1.0)
    axis = np.array([1, 2, 3]) / np.sqrt(14)
    np.testing.assert_allclose(m @ axis, axis, atol=1e-12)
