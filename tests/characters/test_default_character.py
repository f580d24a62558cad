"""The built-in default character: a closed head mesh, its 29-joint rig, weights and setup."""
from __future__ import annotations

import hashlib

import numpy as np
import pytest
import trimesh

from characters.default_head import build_default_character
from characters.default_head.mesh import front_warp, icosphere
from characters.default_head.rig import raycast_first_hit

#: sha256 of the generated mesh, rig and weights. A change here means the default character
#: changed: if that was on purpose, bump GENERATOR_VERSION and update this value.
PINNED_FINGERPRINT = "44cde03309698cd66f115f9cd97302bab056eb445cf5f03d2537b672d05d8eff"


def fingerprint(character) -> str:
    """sha256 over the mesh, joint rest transforms and skin weights (little-endian bytes)."""
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(character.vertices, dtype="<f8").tobytes())
    h.update(np.ascontiguousarray(character.faces, dtype="<i8").tobytes())
    h.update("\0".join(character.rig.joint_names).encode())
    h.update(np.ascontiguousarray(character.rig.rest_world, dtype="<f8").tobytes())
    w = character.weights.tocsr()
    w.sort_indices()
    h.update(np.ascontiguousarray(w.indptr, dtype="<i8").tobytes())
    h.update(np.ascontiguousarray(w.indices, dtype="<i8").tobytes())
    h.update(np.ascontiguousarray(w.data, dtype="<f8").tobytes())
    return h.hexdigest()


REGIONS = {
    "brow_r": ["brow_r_outer", "brow_r_mid", "brow_r_inner"],
    "brow_l": ["brow_l_inner", "brow_l_mid", "brow_l_outer"],
    "lid_r": ["lid_r_outer", "lid_r_mid", "lid_r_inner"],
    "lid_l": ["lid_l_inner", "lid_l_mid", "lid_l_outer"],
    "nose": ["nose_r", "nose_tip", "nose_l"],
    "cheek_r": ["cheek_r_outer", "cheek_r_inner"],
    "cheek_l": ["cheek_l_inner", "cheek_l_outer"],
    "lip_upper": ["lip_upper_r", "lip_upper_mid", "lip_upper_l"],
    "lip_lower": ["lip_lower_r", "lip_lower_mid", "lip_lower_l"],
    "mouth_corners": ["mouth_corner_r", "mouth_corner_l"],
    "jaw": ["jaw"],
}


@pytest.fixture(scope="module")
def ch():
    return build_default_character()


@pytest.fixture(scope="module")
def mesh(ch):
    return trimesh.Trimesh(ch.vertices, ch.faces, process=False)


def test_name_and_load_character_returns_it(ch, default_character):
    assert ch.name == "default"
    assert default_character.name == "default"
    assert fingerprint(default_character) == fingerprint(ch)


def test_mesh_is_manifold_outward_and_open_only_at_the_lip_seam(mesh):
    from characters.default_head.mesh import SPHERE_VERTICES, lip_sides
    assert mesh.is_winding_consistent
    assert mesh.euler_number == 1                     # a sphere cut along one slit
    assert mesh.volume > 0
    # every edge is shared by two faces, except the lip seam's: once on each rim
    edges = np.sort(mesh.edges, axis=1)
    unique, counts = np.unique(edges, axis=0, return_counts=True)
    assert set(counts.tolist()) == {1, 2}
    rim = unique[counts == 1]
    side = lip_sides(mesh.vertices)
    ends = np.unique(rim[side[rim] == 0])
    assert len(ends) == 2                             # the seam's rims meet at the two corners
    assert np.all(np.isin(rim, ends) | (side[rim] != 0))
    upper, lower = (side[rim] > 0).any(axis=1), (side[rim] < 0).any(axis=1)
    assert not np.any(upper & lower) and upper.sum() == lower.sum() == len(rim) // 2 > 20
    copies = mesh.vertices[SPHERE_VERTICES:]          # the rims coincide at rest, on the mouth line
    assert len(copies) == int((side > 0).sum()) == int((side < 0).sum())
    x = np.abs(copies[:, 0])
    assert x.max() < 0.025 and np.all(np.abs(copies[:, 1] + 0.062) < 0.003)
    # no degenerate triangle
    assert mesh.area_faces.min() > 1e-9


def test_mesh_has_enough_triangles(ch):
    assert len(ch.faces) >= 5000
    assert len(ch.faces) == 20480


def test_mesh_is_in_metres_y_up_facing_plus_z(ch):
    lo, hi = ch.bounds
    size = hi - lo
    assert 0.14 <= size[0] <= 0.20          # width, with ears
    assert 0.22 <= size[1] <= 0.26          # height
    assert 0.18 <= size[2] <= 0.25          # depth, with nose
    # the nose is the front-most point and it looks along +Z
    front = ch.vertices[np.argmax(ch.vertices[:, 2])]
    assert abs(front[0]) < 0.005 and -0.05 < front[1] < -0.02
    assert hi[2] > -lo[2]


def test_mesh_is_mirror_symmetric(ch):
    mirrored = ch.vertices * np.array([-1.0, 1.0, 1.0])
    order = np.lexsort(ch.vertices.T)
    order_m = np.lexsort(mirrored.T)
    assert np.allclose(ch.vertices[order], mirrored[order_m], atol=1e-7)


def test_generation_is_deterministic(ch):
    again = build_default_character()
    assert np.array_equal(again.vertices, ch.vertices)
    assert np.array_equal(again.faces, ch.faces)
    assert (again.weights != ch.weights).nnz == 0
    assert fingerprint(again) == fingerprint(ch)


def test_fingerprint_is_pinned(ch):
    assert fingerprint(ch) == PINNED_FINGERPRINT


def test_rig_has_29_joints_head_is_root_at_centre(ch):
    names = ch.rig.joint_names
    assert len(names) == 29
    assert names[0] == "head"
    assert ch.rig.parents[0] == -1
    assert np.all(ch.rig.parents[1:] == 0)
    expected = {"head"} | {j for js in REGIONS.values() for j in js}
    assert set(names) == expected
    centre = ch.rig.rest_positions[0]
    lo, hi = ch.bounds
    assert np.all(centre > lo) and np.all(centre < hi)
    assert np.linalg.norm(centre - 0.5 * (lo + hi)) < 0.03


def test_regions_are_the_eleven_named_with_ordered_joints(ch):
    regions = ch.setup.regions
    assert [r.name for r in regions] == list(REGIONS)
    for r in regions:
        assert list(r.joints) == REGIONS[r.name]
        x = ch.rig.rest_positions[ch.region_joint_indices(r.name), 0]
        assert np.all(np.diff(x) > 0), f"{r.name}: joints not ordered by increasing X"
        assert np.all(r.displacement >= 0.003) and np.all(r.displacement <= 0.03)
    assert max(ch.setup.region("jaw").displacement) > max(ch.setup.region("brow_l").displacement)


def test_left_is_plus_x(ch):
    p = dict(zip(ch.rig.joint_names, ch.rig.rest_positions))
    for name, pos in p.items():
        if "_l_" in name or name.endswith("_l"):
            assert pos[0] > 0, name
        if "_r_" in name or name.endswith("_r"):
            assert pos[0] < 0, name


def test_region_joints_lie_on_the_surface(ch, mesh):
    from trimesh.ray.ray_pyembree import RayMeshIntersector
    caster = RayMeshIntersector(mesh)
    joints = ch.rig.rest_positions[1:]
    origins = joints + np.array([0.0, 0.0, 0.05])
    locations, index_ray, _ = caster.intersects_location(
        origins, np.tile([0.0, 0.0, -1.0], (len(origins), 1)), multiple_hits=True)
    for k, joint in enumerate(joints):
        hits = locations[index_ray == k]
        assert len(hits), ch.rig.joint_names[k + 1]
        first = hits[np.argmax(hits[:, 2])]     # the first surface met coming from the front
        assert np.linalg.norm(first - joint) < 1e-6, ch.rig.joint_names[k + 1]


def test_weights_sum_to_one_at_every_vertex_and_are_sparse(ch):
    w = ch.weights.tocsr()
    assert w.shape == (len(ch.vertices), 29)
    sums = np.asarray(w.sum(axis=1)).reshape(-1)
    assert np.all(sums == 1.0)
    assert w.data.min() > 0.0
    assert np.diff(w.indptr).max() <= 6
    # the back of the head follows only the root
    back = ch.vertices[:, 2] < 0.0
    assert np.all(w[np.flatnonzero(back)][:, 0].toarray() == 1.0)


def test_every_region_joint_drives_the_vertices_at_it(ch):
    w = ch.weights.tocsc()
    for j, name in enumerate(ch.rig.joint_names[1:], start=1):
        nearest = np.argmin(np.linalg.norm(ch.vertices - ch.rig.rest_positions[j], axis=1))
        assert w[nearest, j] > 0.5, name


def test_weights_are_smooth_except_at_the_mouth_and_lid_lines(ch, mesh):
    from characters.default_head.mesh import FEATURES
    from characters.default_head.weights import MOUTH_BAND
    w = ch.weights.toarray()
    a, b = mesh.edges_unique[:, 0], mesh.edges_unique[:, 1]
    jump = np.abs(w[a] - w[b]).max(axis=1)
    x = np.abs(0.5 * (ch.vertices[a, 0] + ch.vertices[b, 0]))
    y = 0.5 * (ch.vertices[a, 1] + ch.vertices[b, 1])
    mouth = (np.abs(y - FEATURES["mouth_y"]) < 0.006) & (x < 0.03)
    ex, ey = FEATURES["eye"]
    lids = (np.abs(y - ey) < 0.005) & (np.abs(x - ex) < 0.015)
    # no seam elsewhere: neighbouring vertices (~2 mm apart) never differ by 0.4 of a weight
    assert jump[~mouth & ~lids].max() < 0.4
    # the mouth line and the lower edge of each upper lid are deliberate hand-overs
    assert jump[mouth].max() > 0.3
    assert jump[lids].max() > 0.3
    # across the mouth band the upper lip never pulls below it, the lower lip and jaw never above
    names = list(ch.rig.joint_names)
    v = ch.vertices
    line = FEATURES["mouth_y"] + 0.0012 * (v[:, 0] / FEATURES["mouth_half_width"]) ** 2
    upper = w[:, [names.index(n) for n in ("lip_upper_r", "lip_upper_mid", "lip_upper_l")]].sum(axis=1)
    lower = w[:, [names.index(n) for n in ("lip_lower_r", "lip_lower_mid", "lip_lower_l", "jaw")]].sum(axis=1)
    assert upper[v[:, 1] < line - MOUTH_BAND].max() == 0.0
    assert lower[v[:, 1] > line + MOUTH_BAND].max() == 0.0


def test_canvases_cover_every_region_in_a_face_layout(ch):
    canvases = ch.setup.canvases
    regions = {r.name for r in ch.setup.regions}
    assert {c.region for c in canvases} == regions
    assert all(c.region in regions for c in canvases)
    rects = {c.name: c.rect for c in canvases}
    for c in canvases:
        x0, y0, x1, y1 = c.rect
        assert 0.0 <= x0 < x1 <= 1.0 and 0.0 <= y0 < y1 <= 1.0
    for a in canvases:                      # no two boxes overlap or touch
        for b in canvases:
            if a.name < b.name:
                ax0, ay0, ax1, ay1 = a.rect
                bx0, by0, bx1, by1 = b.rect
                assert ax1 < bx0 or bx1 < ax0 or ay1 < by0 or by1 < ay0, (a.name, b.name)
    cy = {n: 0.5 * (r[1] + r[3]) for n, r in rects.items()}
    cx = {n: 0.5 * (r[0] + r[2]) for n, r in rects.items()}
    assert cy["brow_l"] > cy["lid_l"] > cy["nose"] > cy["lip_upper"] > cy["lip_lower"] > cy["jaw"]
    assert cx["brow_r"] < 0.5 < cx["brow_l"] and cx["cheek_r"] < cx["nose"] < cx["cheek_l"]
    for c in canvases:
        if c.name == "jaw_side":
            assert np.allclose(c.view, [-1, 0, 0]) and c.region == "jaw"
        else:
            assert np.allclose(c.view, [0, 0, -1]), c.name
            assert np.allclose(c.right, [1, 0, 0]), c.name


def test_icosphere_and_warp_are_well_formed():
    v, f = icosphere(2)
    assert len(f) == 320 and len(v) == 162
    assert np.allclose(np.linalg.norm(v, axis=1), 1.0)
    w = front_warp(v, 0.7, (0.0, 0.0, 1.0))
    assert np.allclose(np.linalg.norm(w, axis=1), 1.0)
    assert np.all(w[:, 2] >= v[:, 2] - 1e-12)       # every direction moved towards +Z
    with pytest.raises(ValueError, match="k: expected"):
        front_warp(v, 1.0)
    with pytest.raises(ValueError, match="directions: expected"):
        front_warp(v[:, :2])


def test_raycast_reports_a_miss_clearly(ch):
    with pytest.raises(ValueError, match="misses the mesh"):
        raycast_first_hit(ch.vertices, ch.faces, [[1.0, 1.0, 1.0]], (0.0, 0.0, -1.0))


def test_example_expression_through_the_posing_session(ch):
    from characters.default_head.demo_pose import EXPRESSION, posed_example
    from core.posing import SessionOptions
    # the paper's method as written: no reach limits, the jaw translates
    vertices, positions = posed_example(ch, options=SessionOptions(reach=False, hinges=False))
    moved = positions - ch.rig.rest_positions
    names = list(ch.rig.joint_names)
    for region, targets in EXPRESSION.items():
        for joint, offset in targets.items():
            # x, y exactly as drawn on the front canvas; depth from the ray cast onto R_m
            assert np.allclose(moved[names.index(joint), :2], offset[:2], atol=1e-9), joint
    assert np.all(moved[names.index("nose_tip")] == 0)
    assert vertices.shape == ch.vertices.shape
    shift = np.linalg.norm(vertices - ch.vertices, axis=1)
    assert shift[ch.vertices[:, 2] < 0].max() == 0.0          # the back of the head stays
    assert 0.005 < shift.max() < 0.03


@pytest.mark.parametrize("orthographic", [False, True])
def test_render_png_writes_a_picture_of_the_face(ch, tmp_path, orthographic):
    from PIL import Image
    from characters.default_head.paint import paint
    from characters.render import BACKGROUND, render_png
    path = render_png(ch.vertices, ch.faces, tmp_path / "head.png", joints=ch.rig.rest_positions,
                      size=(64, 48), colours=paint(ch.vertices), orthographic=orthographic)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with Image.open(path) as im:
        assert im.size == (64, 48) and im.mode == "RGB"
        rgb = np.asarray(im)
    background = np.rint(np.array(BACKGROUND) * 255)
    covered = np.any(np.abs(rgb.astype(float) - background) > 3, axis=2)
    assert covered[24, 32]                      # the face is in the middle
    assert not covered[0, 0] and not covered[47, 63]
    assert 0.2 < covered.mean() < 0.8


def test_render_rejects_bad_shapes(ch):
    from characters.render import render_rgb
    with pytest.raises(ValueError, match="vertices: expected"):
        render_rgb(ch.vertices[:, :2], ch.faces)
    with pytest.raises(ValueError, match="colours: expected"):
        render_rgb(ch.vertices, ch.faces, colours=np.zeros((3, 3)))


def test_default_character_round_trips_through_the_character_format(ch, tmp_path):
    from characters import load_character
    from characters.format import save_character
    manifest = save_character(ch, tmp_path)
    back = load_character(manifest)
    assert back.name == "default"
    assert np.array_equal(back.vertices, ch.vertices)
    assert np.array_equal(back.faces, ch.faces)
    assert back.rig.joint_names == ch.rig.joint_names
    assert np.array_equal(back.rig.rest_world, ch.rig.rest_world)
    assert abs(back.weights - ch.weights).max() == 0.0
    assert back.setup_hash() == ch.setup_hash()
    assert fingerprint(back) == fingerprint(ch)


def test_every_front_canvas_lands_on_the_face_everywhere(ch):
    """The corners of each region's deformation space B, seen from the front, are on the mesh:
    a stroke anywhere on a front canvas puts the joints on the surface (§4.2.1)."""
    for c in ch.setup.canvases:
        if not np.allclose(c.view, [0, 0, -1]):
            continue
        region = ch.setup.region(c.region)
        rest = ch.rig.rest_positions[ch.region_joint_indices(region.name)]
        lo, hi = rest.min(axis=0) - region.displacement, rest.max(axis=0) + region.displacement
        corners = np.array([[x, y, 1.0] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])])
        hits = raycast_first_hit(ch.vertices, ch.faces, corners, (0.0, 0.0, -1.0))
        assert np.all(hits[:, 2] > 0.0), c.name        # on the front of the head


def test_an_open_mouth_shows_the_inside_dark_a_closed_one_does_not(ch):
    """The lip seam opens onto the inside of the head: ``render`` draws back faces seen through a
    mesh's boundary flat ``INSIDE`` (a closed mesh, or the seam shut at rest, shows none)."""
    from characters.expressions import EXPRESSIONS, pose_expression
    from characters.render import INSIDE, render_rgb
    from core.posing import PosingSession
    from core.skinning import skin

    def inside_pixels(vertices):
        rgb = render_rgb(vertices, ch.faces, size=(96, 96), supersample=1).astype(np.float64) / 255.0
        return int((np.abs(rgb - np.asarray(INSIDE)).max(axis=2) < 0.02).sum())

    assert inside_pixels(ch.vertices) == 0
    pose = pose_expression(PosingSession(ch), EXPRESSIONS["jaw open"])
    assert inside_pixels(skin(ch, pose.positions, pose.rotations)) > 5
