"""Retargeting (paper §5.1, "sketch once, use many"): a pose sketched on the default head, saved
to a pose file and applied to other characters with the same region names.

Assets: the Lee Perry-Smith head scan (CC-BY 3.0, shared/assets/lee-perry-smith/LICENSE.txt),
rigged by ``characters.autorig``; the MakeHuman base mesh and default rig (CC0,
shared/assets/makehuman/LICENSE.ASSETS.md), its face bones made a face character by
``characters.makehuman``.

"Landing inside the deformation space" is read the way the method maps each surface: a canvas
curve fixes a joint's coordinates in the canvas plane (along its right and up axes, exactly
inside B) and the ray cast finds its depth on the face (§4.2.1), so depth is checked as "on the
surface"; mesh and billboard curves are normalised in B on every axis and land inside B.
"""
import numpy as np
import pytest
import trimesh

from core import mapping
from core.events import Billboard
from core.posing import PosingSession, SessionOptions, region_limits
from characters.posefile import check_pose_fits, read_pose, write_pose
from tests.characters.test_gltf_export import gltf_validator  # noqa: F401  (fixture)
from tests.characters.test_posefile import canvas_stroke, mesh_stroke, run


def full_expression(character):
    """Every region posed: canvas strokes on nine regions, the jaw on the mesh, the nose on a billboard."""
    from core.events import StrokeSample
    s = PosingSession(character)
    x = np.linspace(0.05, 0.95, 13)
    for k, r in enumerate(character.setup.regions):
        if r.name in ("jaw", "nose"):
            continue
        canvas = next(c.name for c in character.setup.canvases if c.region == r.name)
        run(s, canvas_stroke(canvas, x, 0.5 + (0.35 if k % 2 else -0.3) * np.sin(x * np.pi), stroke=k + 1))
    jaw = character.rig.rest_positions[character.region_joint_indices("jaw")][0]
    pts = jaw + np.linspace(-1, 1, 9)[:, None] * np.array([0.02, 0.0, 0.0]) * character.scale
    run(s, mesh_stroke(pts + [0, -0.01 * character.scale, 0]))
    m = s.regions["nose"]
    centre = (m.box[0] + m.box[1]) / 2
    side = np.array([-1.0, 0.0, 0.0])
    bb = Billboard(point=tuple(centre), normal=tuple(-side))
    pts = centre + np.linspace(-1, 1, 8)[:, None] * np.array([0.0, 0.015, 0.01]) * character.scale
    n = len(pts)
    run(s, [StrokeSample(t=i / 240, stroke=99, surface="billboard", phase="down" if i == 0 else "up" if i == n - 1
                         else "move", origin=tuple(p - side * 10.0), direction=tuple(side), billboard=bb, region="nose")
            for i, p in enumerate(pts)])
    return s


@pytest.fixture(scope="module")
def default_pose_file(tmp_path_factory):
    from characters import load_character
    default = load_character("default")
    s = full_expression(default)
    surfaces = {r: s.region_surface(r) for r in s.regions}
    assert surfaces["jaw"] == "mesh" and surfaces["nose"] == "billboard"
    assert all(v == "canvas" for k, v in surfaces.items() if k not in ("jaw", "nose"))
    return write_pose(tmp_path_factory.mktemp("poses") / "expression.pose.json", s.state(), character=default)


@pytest.fixture(scope="module", params=["default", "lee-perry-smith", "makehuman"])
def target(request):
    if request.param == "default":
        from characters import load_character
        return load_character("default")
    if request.param == "lee-perry-smith":
        from characters.autorig import lee_perry_smith_character
        return lee_perry_smith_character(request.getfixturevalue("lee_perry_smith_path"))
    if request.param == "makehuman":
        from characters.makehuman import makehuman_face
        return makehuman_face(request.getfixturevalue("shared_assets") / "makehuman")
    raise AssertionError(request.param)


def test_default_pose_lands_in_every_region_of_the_target(default_pose_file, target):
    pose = read_pose(default_pose_file)
    check_pose_fits(default_pose_file, pose.state, target)
    # hinges off: the joints a hinge carries (the lower lip on the jaw) leave the surface on
    # purpose (tests/core/test_hinge.py); here every joint lands where the pose maps it
    session = PosingSession(target, SessionOptions(hinges=False))
    positions = session.load_state(pose.state).positions
    mesh = trimesh.Trimesh(target.vertices, target.faces, process=False)
    tol = 1e-6 * target.scale
    moved = 0
    for region in target.setup.regions:
        name = region.name
        entry = pose.state["regions"][name]
        joints = positions[target.region_joint_indices(name)]
        box = session.deformation_space(name)
        moved += np.abs(joints - target.rig.rest_positions[target.region_joint_indices(name)]).max() > tol
        if entry["surface"] == "canvas":
            canvas = target.setup.canvas(session.region_state(name).canvas)
            for axis in (canvas.right, canvas.up):
                lo, hi = mapping.box_extent(box, axis)
                along = joints @ axis
                assert np.all(along >= lo - tol) and np.all(along <= hi + tol), (name, along, lo, hi)
            if name in session.limited:
                # the limits scaled the stroke: after the depth cast too, so the joints may lie
                # between rest and the hit (docs/method.md); they are within the region's reach
                assert region_limits(target)[name].limit(joints)[1] > 1 - 1e-9, name
                continue
            depth = trimesh.proximity.closest_point(mesh, joints)[1]
            rows = (joints - canvas.view * target.scale).tolist()
            hit = ~np.isnan(session.caster.along(canvas.view).distances(rows))
            assert np.all(depth[hit] < tol), (name, depth)
        else:
            assert np.all(joints >= box[0] - tol) and np.all(joints <= box[1] + tol), (name, joints, box)
    assert moved == len(target.setup.regions)                         # every region really posed


def test_retargeted_pose_is_the_same_curve_in_normalised_terms(default_pose_file, target):
    """The target's own state reads back the pose's canvas edit points unchanged."""
    pose = read_pose(default_pose_file)
    session = PosingSession(target)
    session.load_state(pose.state)
    again = session.state()
    for name, entry in pose.state["regions"].items():
        if entry["surface"] == "canvas" and len(entry["edit_points"]) == session.regions[name].count:
            np.testing.assert_allclose(again["regions"][name]["edit_points"], entry["edit_points"], atol=1e-12)


def test_default_animation_exports_on_the_target(tmp_path, target, gltf_validator):
    """An animation keyed on the default head, exported onto each character: the validator finds
    no error and at each key the file holds the target's own retargeted key pose."""
    from characters import load_character
    from characters.gltf_build import animation_positions, pose_positions
    from characters.gltf_import import read_joint_tracks
    from characters.gltf_export import export_positions
    from tests.characters.test_gltf_export import assert_valid, three_key_animation
    anim, _ = three_key_animation(load_character("default"), "smooth")
    path = export_positions(tmp_path / f"{target.name}.glb", target, *animation_positions(target, anim, 20),
                            animation_name="sketchx-animation")
    assert_valid(gltf_validator(path))
    tracks = read_joint_tracks(path)
    assert tracks.joint_names == target.rig.joint_names
    expected = pose_positions(target, [k.pose for k in anim.keys])
    for k, key in enumerate(anim.keys):
        f = int(np.argmin(np.abs(tracks.times - key.time)))
        assert abs(tracks.times[f] - key.time) < 1e-6
        assert np.abs(tracks.positions[f] - expected[k]).max() < 1e-6 * target.scale
    assert np.abs(expected[1] - target.rig.rest_positions).max() > 1e-3 * target.scale
