"""The automatic face rig on real heads, the setup proposal, and retargeting onto them.

Assets: Lee Perry-Smith head scan (CC-BY 3.0, shared/assets/lee-perry-smith/LICENSE.txt);
MediaPipe canonical face (Apache-2.0, shared/assets/mediapipe/LICENSE), whose landmark indices
have a published meaning (105/334 brows, 159/386 upper lids, 4 nose tip, 61/291 mouth corners,
0/17 lip middles, 199 chin, ...).
"""
from __future__ import annotations

import numpy as np
import pytest

from core.raycast import RayCaster
from characters.autorig import (FACE_JOINT_LAYOUT, auto_face_rig, lee_perry_smith_character,
                                        propose_setup)
from characters.mesh_import import read_mesh

MEDIAPIPE = {"brow_r_outer": 70, "brow_r_mid": 105, "brow_r_inner": 107, "brow_l_mid": 334,
             "lid_r_outer": 160, "lid_r_mid": 159, "lid_r_inner": 157, "lid_l_mid": 386,
             "nose_tip": 4, "nose_r": 129, "cheek_r_outer": 50, "cheek_r_inner": 36,
             "lip_upper_r": 39, "lip_upper_mid": 0, "lip_lower_r": 181, "lip_lower_mid": 17,
             "mouth_corner_r": 61, "mouth_corner_l": 291, "jaw": 199}


@pytest.fixture(scope="module")
def lps(lee_perry_smith_path):
    return lee_perry_smith_character(lee_perry_smith_path)


@pytest.fixture(scope="module")
def mediapipe(shared_assets):
    v, f = read_mesh(shared_assets / "mediapipe" / "canonical_face_model.obj")
    return v, auto_face_rig(v, f, "mediapipe")


def _pos(c):
    return dict(zip(c.rig.joint_names, c.rig.rest_positions))


def test_same_rig_and_setup_names_as_the_default(lps, default_character):
    assert set(lps.rig.joint_names) == set(default_character.rig.joint_names)
    assert len(lps.rig) == 29 and lps.rig.parents[0] == -1 and (lps.rig.parents[1:] == 0).all()
    assert [(r.name, r.joints) for r in lps.setup.regions] == \
           [(r.name, r.joints) for r in default_character.setup.regions]
    assert [(c.name, c.region, c.rect) for c in lps.setup.canvases] == \
           [(c.name, c.region, c.rect) for c in default_character.setup.canvases]
    assert lps.setup_hash() == default_character.setup_hash()


def test_joints_lie_on_the_surface(lps):
    caster = RayCaster(lps.vertices, lps.faces)
    on = lps.rig.rest_positions[1:]
    gap = np.linalg.norm(caster.nearest(on)[0] - on, axis=1)
    assert gap.max() < 1e-9 * lps.scale
    # the root is inside the head, behind the nose
    head = lps.rig.rest_positions[0]
    assert lps.bounds[0][2] < head[2] < _pos(lps)["nose_tip"][2] - 0.3 * lps.metadata["face_box"]["height"]


def test_landmarks_land_on_brows_lids_nose_and_lips(lps):
    """Lee Perry-Smith (units are not metres: the head is about +-4.3 x +-4.0 x +-2.6)."""
    p = _pos(lps)
    rows = [("brow_r_mid", "brow_l_mid"), ("lid_r_mid", "lid_l_mid"), ("nose_tip",), ("lip_upper_mid",),
            ("lip_lower_mid",), ("jaw",)]
    heights = [np.mean([p[n][1] for n in row]) for row in rows]
    assert heights == sorted(heights, reverse=True)
    assert p["lip_lower_mid"][1] < p["mouth_corner_r"][1] < p["lip_upper_mid"][1]
    # the nose tip is the frontmost joint; the brow ridge overhangs the closed lids
    z = {n: q[2] for n, q in p.items()}
    assert max(z, key=z.get) == "nose_tip"
    assert z["brow_r_mid"] > z["lid_r_mid"] and z["brow_l_mid"] > z["lid_l_mid"]
    caster = RayCaster(lps.vertices, lps.faces)

    def depth(x, y):
        return caster.cast(np.array([[x, y, 100.0]]), np.array([[0.0, 0.0, -1.0]]))[0][0, 2]

    lo, up, nose, jaw = p["lip_lower_mid"], p["lip_upper_mid"], p["nose_tip"], p["jaw"]
    assert lo[2] > depth(lo[0], (lo[1] + jaw[1]) / 2)     # the lower lip stands out of its sulcus
    assert up[2] > depth(up[0], (up[1] + nose[1]) / 2)    # the upper lip stands out below the nose
    # left joints are on +X, mirrored about the nose
    half = lps.metadata["face_box"]["half_width"]
    for name in p:
        if "_r" in name:
            twin = p[name.replace("_r", "_l", 1)]
            assert p[name][0] < nose[0] < twin[0]
            assert abs((nose[0] - p[name][0]) - (twin[0] - nose[0])) < 0.1 * half
            assert abs(p[name][1] - twin[1]) < 0.1 * half


def test_weights_keep_regions_apart(lps):
    w = lps.weights.toarray()
    names = lps.rig.joint_names
    near = np.argmin(np.linalg.norm(lps.vertices[None] - lps.rig.rest_positions[:, None], axis=2), axis=1)
    for j, n in enumerate(names[1:], start=1):
        assert w[near[j], j] > 0.5, n
    upper = [names.index(n) for n in ("lip_upper_r", "lip_upper_mid", "lip_upper_l")]
    assert w[near[names.index("lip_lower_mid")], upper].sum() < 0.1
    brow = [names.index(n) for n in ("brow_r_outer", "brow_r_mid", "brow_r_inner")]
    assert w[near[names.index("lid_r_mid")], brow].sum() < 0.2


def test_mediapipe_landmarks_match_the_published_ones(mediapipe):
    v, c = mediapipe
    p = _pos(c)
    height = c.metadata["face_box"]["height"]
    for joint, index in MEDIAPIPE.items():
        assert np.linalg.norm(p[joint] - v[index]) < 0.06 * height, joint


def test_joint_layout_override(shared_assets):
    v, f = read_mesh(shared_assets / "mediapipe" / "canonical_face_model.obj")
    base = _pos(auto_face_rig(v, f, "a"))
    fx, fy = FACE_JOINT_LAYOUT["jaw"]
    moved = _pos(auto_face_rig(v, f, "b", joint_layout={"jaw": (fx, fy + 0.05)}))
    assert moved["jaw"][1] > base["jaw"][1]
    assert np.allclose(moved["nose_tip"], base["nose_tip"])
    with pytest.raises(ValueError, match="unknown joint"):
        auto_face_rig(v, f, "c", joint_layout={"ear": (0, 0)})


def test_a_pose_from_the_default_lands_in_every_deformation_space(lps, default_character):
    """Sketch once on the default (canvas edit points), apply the state to Lee Perry-Smith."""
    from core.posing import PosingSession

    src = PosingSession(default_character)
    regions = {}
    for r in default_character.setup.regions:
        t = len(r.joints)
        xs = np.linspace(0.1, 0.9, max(t, 2))
        regions[r.name] = {"surface": "canvas", "canvas": r.name,
                           "edit_points": [[float(x), float(0.8 - 0.6 * x)] for x in xs][:max(t, 2)]}
    src.load_state({"version": 1, "regions": regions})
    dst = PosingSession(lps)
    dst.load_state(src.state())
    pos = dst.positions
    moved = np.linalg.norm(pos - lps.rig.rest_positions, axis=1)
    assert moved[1:].max() > 0
    for r in lps.setup.regions:
        box = dst.deformation_space(r.name)
        idx = lps.region_joint_indices(r.name)
        tol = 1e-9 * lps.scale
        assert (pos[idx, :2] >= box[0][:2] - tol).all() and (pos[idx, :2] <= box[1][:2] + tol).all(), r.name


def test_propose_setup_recovers_the_default_regions(default_character):
    c = default_character
    s = propose_setup(c.rig.joint_names, c.rig.parents, c.rig.rest_positions)
    assert [(r.name, r.joints) for r in s.regions] == [(r.name, r.joints) for r in c.setup.regions]
    assert all(c.region == c.name for c in s.canvases) and len(s.canvases) == len(s.regions)


def test_propose_setup_from_positions_only():
    """Unnamed joints: rows by height, sides by X, ordered by increasing X."""
    names = ["root"] + [f"j{i}" for i in range(8)]
    pos = np.array([[0, 0, 0],
                    [-2, 1, 1], [-1, 1, 1], [1, 1, 1], [2, 1, 1],      # a top row, two per side
                    [-1.5, -1, 1], [-0.5, -1, 1], [0.5, -1, 1], [0, -1.1, 1]], float)
    s = propose_setup(names, [-1] + [0] * 8, pos)
    joints = {r.name: r.joints for r in s.regions}
    assert joints == {"j_1": ("j4", "j5", "j7", "j6"), "j_2_r": ("j0", "j1"), "j_2_l": ("j2", "j3")}
