"""Eq. 1 edit points (paper §4), worked by hand, and the optional pre-stages."""
import numpy as np
import pytest

from core import kernels, stroke as st

S = np.array([[0.0], [1.0], [4.0], [9.0], [16.0]])      # n = 5, s_i = i^2


def test_eq1_three_edit_points_integer_indices():
    # idx = i·(5−1)/(3−1) = 0, 2, 4
    assert st.edit_points(S, 3).ravel().tolist() == [0.0, 4.0, 16.0]


def test_eq1_seven_edit_points_fractional_indices():
    # idx = i·4/6 = 0, 2/3, 4/3, 2, 8/3, 10/3, 4
    want = [0.0, 2 / 3, 1 + 3 / 3, 4.0, 4 + 5 * 2 / 3, 9 + 7 / 3, 16.0]
    np.testing.assert_allclose(st.edit_points(S, 7).ravel(), want, rtol=0, atol=1e-12)


def test_eq1_fractional_in_2d():
    s = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]])
    # four edit points: idx 0, 2/3, 4/3, 2
    np.testing.assert_allclose(st.edit_points(s, 4),
                               [[0, 0], [4 / 3, 0], [2, 2 / 3], [2, 2]], atol=1e-12)


@pytest.mark.parametrize("t, count, drive", [(1, 3, [1]), (2, 3, [0, 1]), (3, 3, [0, 1, 2]),
                                             (7, 7, list(range(7)))])
def test_edit_point_counts_and_driving_points(t, count, drive):
    assert st.edit_point_count(t) == count
    assert st.joint_edit_points(t).tolist() == drive


def test_one_joint_region_uses_middle_of_three():
    ep = st.edit_points(S, st.edit_point_count(1))
    assert ep[st.joint_edit_points(1)].ravel().tolist() == [4.0]


def test_two_joint_region_uses_first_and_middle():
    ep = st.edit_points(S, st.edit_point_count(2))
    assert ep[st.joint_edit_points(2)].ravel().tolist() == [0.0, 4.0]


def test_two_joint_ends_option():
    assert st.joint_edit_points(2, two_joint_ends=True).tolist() == [0, 2]
    ep = st.edit_points(S, 3)
    assert ep[st.joint_edit_points(2, True)].ravel().tolist() == [0.0, 16.0]


def test_edit_points_with_fewer_samples_than_edit_points():
    s = np.array([[0.0, 0.0], [1.0, 0.0]])
    np.testing.assert_allclose(st.edit_points(s, 3), [[0, 0], [0.5, 0], [1, 0]])


def test_arc_length_edit_points_are_evenly_spaced():
    # a slow start (dense samples) then a fast finish: eq. 1 bunches up, arc length does not
    s = np.array([[0.0, 0], [0.1, 0], [0.2, 0], [0.3, 0], [1.0, 0]])
    np.testing.assert_allclose(st.edit_points(s, 3)[:, 0], [0.0, 0.2, 1.0])
    np.testing.assert_allclose(st.lerp(s, st.edit_point_indices(s, 3, arc_length=True))[:, 0], [0.0, 0.5, 1.0])


def test_against_order():
    s = np.array([[1.0, 0], [0.0, 0]])
    assert st.against_order(s, [1.0, 0])
    assert not st.against_order(s[::-1], [1.0, 0])
    assert not st.against_order(s, [0.0, 1.0])


def test_one_euro_filter_smooths_jitter_and_is_deterministic():
    rng = np.random.default_rng(1)
    t = np.arange(200) / 240.0
    noisy = np.stack([np.full(200, 0.5), np.full(200, 0.5)], axis=1) + rng.normal(0, 0.01, (200, 2))
    f1, f2 = st.OneEuroFilter(), st.OneEuroFilter()
    out1 = np.array([f1(ti, x) for ti, x in zip(t, noisy)])
    out2 = np.array([f2(ti, x) for ti, x in zip(t, noisy)])
    assert out1.tobytes() == out2.tobytes()
    assert out1[50:].std(axis=0).max() < noisy[50:].std(axis=0).min() / 3
    with pytest.raises(ValueError):
        st.OneEuroFilter(min_cutoff=0)


def eq1_points_2d(xs: list, ys: list, count: int, expected=None) -> np.ndarray:
    """``(count, 2)`` edit points of 2D samples by the kernel a canvas stroke runs per sample
    (``core.kernels.stroke_points_2d``, no old curve); ``expected`` : (2,) or None."""
    s = np.column_stack([np.asarray(xs, dtype=np.float64), np.asarray(ys, dtype=np.float64)])
    e = np.zeros(0) if expected is None else np.array(expected, dtype=np.float64).reshape(2)
    out = np.empty((count, 2))
    kernels.stroke_points_2d(*kernels.NO_CURVE, False, 0.0, 0.0, s, len(s), np.zeros(len(s)), e, True, out)
    return out


def test_the_canvas_fast_path_is_eq1_to_the_bit():
    """The session's per-sample canvas path gives the very bits of ``edit_points`` / ``lerp``
    at eq. 1's indices, forwards and read backwards."""
    rng = np.random.default_rng(7)
    for n in (2, 3, 5, 17, 120):
        pts = rng.random((n, 2))
        xs, ys = pts[:, 0].tolist(), pts[:, 1].tolist()
        for count in (3, 4, 7):
            assert eq1_points_2d(xs, ys, count).tobytes() == st.edit_points(pts, count).tobytes()
            d = pts[-1] - pts[0]
            back = st.lerp(pts, st.edit_point_indices(pts, count, expected=-d))
            assert eq1_points_2d(xs, ys, count, -d).tobytes() == back.tobytes()
            np.testing.assert_allclose(back, st.edit_points(pts[::-1], count), rtol=0, atol=1e-12)


def test_edit_point_indices_read_a_stroke_against_the_order_backwards():
    s = np.array([[0.0, 0], [0.1, 0], [0.2, 0], [0.3, 0], [1.0, 0]])
    assert st.edit_point_indices(s, 3).tolist() == [0.0, 2.0, 4.0]
    assert st.edit_point_indices(s, 3, expected=[-1.0, 0]).tolist() == [4.0, 2.0, 0.0]
    assert st.edit_point_indices(s, 3, expected=[0.0, 1.0]).tolist() == [0.0, 2.0, 4.0]
    np.testing.assert_allclose(st.edit_point_indices(s, 3, arc_length=True), [0.0, 3 + 2 / 7, 4.0])
