"""Deformation space B and the map M (paper §4.2), on a hand-computed box."""
import numpy as np

from core import mapping


def test_deformation_space_and_map_by_hand():
    box = mapping.rest_box([[1, 2, 3], [3, 5, 4], [2, 3, 3.5]])
    np.testing.assert_array_equal(box, [[1, 2, 3], [3, 5, 4]])
    b = mapping.deformation_space(box, [0.5, 1, 0])
    np.testing.assert_array_equal(b, [[0.5, 1, 3], [3.5, 6, 4]])
    a, f = mapping.affine_map([0, 0, 0], [1, 1, 1], b[0], b[1])
    # a = (b1 − b0)/(c1 − c0) = (3, 5, 1); f = b1 − c1·a = (0.5, 1, 3)
    np.testing.assert_array_equal(a, [3, 5, 1])
    np.testing.assert_array_equal(f, [0.5, 1, 3])
    np.testing.assert_array_equal(a * np.array([0.5, 0.2, 1.0]) + f, [2.0, 2.0, 4.0])


def test_map_with_a_non_unit_canvas():
    a, f = mapping.affine_map([2, 10], [4, 20], [0, 0], [1, 5])
    np.testing.assert_allclose(a * np.array([3, 15]) + f, [0.5, 2.5])


def test_canvas_frame_front_and_side():
    front = mapping.CanvasFrame([0, 0, -1], [0, 1, 0])
    np.testing.assert_array_equal(front.right, [1, 0, 0])
    box = np.array([[1.0, 2, 3], [3, 5, 4]])
    a, f = front.map_coefficients(box)
    np.testing.assert_array_equal(a * np.array([0.0, 1.0]) + f, [1, 5])
    side = mapping.CanvasFrame([-1, 0, 0], [0, 1, 0])      # looking along −X: right is −Z
    np.testing.assert_array_equal(side.right, [0, 0, -1])
    a, f = side.map_coefficients(box)
    np.testing.assert_allclose(a * np.array([0.0, 0.0]) + f, [-4, 2])


def test_normalise_round_trip_and_flat_axes():
    box = np.array([[0.0, 0, 1], [2, 4, 1]])
    p = np.array([[1.0, 1, 1]])
    u = mapping.normalise_in_box(p, box)
    np.testing.assert_array_equal(u, [[0.5, 0.25, 0.5]])
    np.testing.assert_array_equal(mapping.denormalise_in_box(u, box), p)


def test_billboard_map_moves_parallel_to_the_plane():
    bb = mapping.BillboardFrame([0, 0, 5], [1, 0, 1])
    rest = np.array([[0.0, 0, 0], [1, 0, 0]])
    box = np.array([[0.0, -1, -1], [1, 1, 1]])
    pts = bb.intersect([[0, 0, 10], [0.3, 0.2, 10]], [[0, 0, -1], [0, 0, -1]])
    moved = bb.map_to_box(pts, box, rest)
    np.testing.assert_allclose((moved - rest) @ bb.normal, 0, atol=1e-12)


def test_pixel_ray_through_the_centre_and_a_corner():
    from core import camera
    view = camera.look_at([0, 0, 2], [0, 0, 0])
    proj = camera.perspective(90.0, 1.0, 0.1, 100.0)
    o, d = camera.pixel_ray(50, 50, view, proj, (0, 0, 100, 100))
    np.testing.assert_allclose(d, [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(o, [0, 0, 1.9], atol=1e-9)
    # top-left pixel, 90° fov: the ray goes up-left at 45° in each axis
    o, d = camera.pixel_ray(0, 0, view, proj, (0, 0, 100, 100))
    np.testing.assert_allclose(d, np.array([-1, 1, -1]) / np.sqrt(3), atol=1e-12)


def test_camera_form_of_a_mesh_sample():
    from core import camera
    from core.events import event_from_dict
    view = camera.look_at([0, 0, 2], [0, 0, 0])
    proj = camera.perspective(60.0, 2.0, 0.1, 10.0)
    e = event_from_dict({"t": 0, "kind": "sample", "stroke": 1, "phase": "down", "surface": "mesh",
                         "px": 100, "py": 50, "camera": {"view": view.T.ravel().tolist(),
                                                         "projection": proj.T.ravel().tolist(),
                                                         "viewport": [0, 0, 200, 100]}})
    np.testing.assert_allclose(e.direction, [0, 0, -1], atol=1e-12)
    import pytest
    from core.errors import EventError
    with pytest.raises(EventError, match="camera.viewport"):
        event_from_dict({"t": 0, "kind": "sample", "stroke": 1, "phase": "down", "surface": "mesh",
                         "px": 1, "py": 1, "camera": {"view": view.T.ravel().tolist(),
                                                      "projection": proj.T.ravel().tolist(), "viewport": [0, 0]}})
