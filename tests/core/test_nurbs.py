"""EP curves: cubic NURBS through the edit points, Maya knot convention (paper §4)."""
import numpy as np
import pytest

from core.nurbs import EPCurve


@pytest.mark.parametrize("k", [3, 4, 5, 7])
def test_counts_and_interpolation(k):
    ep = np.random.default_rng(k).random((k, 3))
    c = EPCurve(ep)
    assert c.control_points.shape == (k + 2, 3)          # t + 2 control points
    assert len(c.knots) == 2 * 3 + k - 2                 # Maya: 2·degree + t − 2
    assert len(c.full_knots) == k + 6
    assert np.all(c.weights == 1)
    np.testing.assert_allclose(c.evaluate(np.arange(k)), ep, atol=1e-12)


def test_maya_knots_for_three_edit_points():
    c = EPCurve([[0, 0], [1, 1], [2, 0]])
    assert c.knots.tolist() == [0, 0, 0, 1, 2, 2, 2]


def test_moving_an_edit_point_reshapes_the_curve():
    c = EPCurve([[0, 0], [1, 1], [2, 0], [3, 1]])
    c2 = EPCurve([[0, 0], [1, 2], [2, 0], [3, 1]])
    np.testing.assert_allclose(c2.evaluate(1.0), [1, 2], atol=1e-12)
    np.testing.assert_allclose(c2.evaluate([0.0, 2.0, 3.0]), [[0, 0], [2, 0], [3, 1]], atol=1e-12)
    assert not np.allclose(c.evaluate(0.5), c2.evaluate(0.5))


def test_natural_ends():
    c = EPCurve([[0.0, 0], [1, 1], [2, 0], [3, 1]])
    d2 = c._spline.derivative(2)
    np.testing.assert_allclose(d2([0.0, 3.0]), 0, atol=1e-9)


def test_bad_input():
    with pytest.raises(ValueError, match="edit points"):
        EPCurve([[0, 0]])
