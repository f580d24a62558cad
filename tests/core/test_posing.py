"""The posing session on real geometry: the default character and the Lee Perry-Smith head.

The Lee Perry-Smith head scan is CC-BY 3.0 (shared/assets/lee-perry-smith/LICENSE.txt); its
29-joint test rig is the project's own (``characters.autorig``).
"""
import math
from dataclasses import replace

import numpy as np
import pytest
import trimesh

from core import mapping, stroke as st
from core.errors import RegionError, StrokeError
from core.events import Billboard, Command, StrokeSample
from core.posing import PosingSession, SessionOptions, retarget
from core.skinning import skin


@pytest.fixture(scope="module", params=["default", "lee-perry-smith"])
def character(request):
    if request.param == "default":
        from characters import load_character
        return load_character("default")
    path = request.getfixturevalue("lee_perry_smith_path")
    from characters.autorig import lee_perry_smith_character
    return lee_perry_smith_character(path)


@pytest.fixture(scope="module")
def caster(character):
    from core.raycast import RayCaster
    return RayCaster(character.vertices, character.faces)


#: The paper's method as written (§4): no reach limits, hinge joints translate like any other.
#: The stages beyond the paper are tested in tests/core/test_reach.py and test_hinge.py.
PAPER = SessionOptions(reach=False, hinges=False)


@pytest.fixture
def session(character, caster):
    return PosingSession(character, PAPER, caster=caster)


@pytest.fixture(scope="module")
def surface_distance(character):
    """Distance of points to R_m by trimesh's own closest-point query (an independent check)."""
    mesh = trimesh.Trimesh(character.vertices, character.faces, process=False)

    def dist(points):
        return trimesh.proximity.closest_point(mesh, np.asarray(points))[1]
    return dist


def canvas_stroke(canvas, xs, ys, stroke=1, t0=0.0):
    n = len(xs)
    return [StrokeSample(t=t0 + i / 240, stroke=stroke, surface="canvas", canvas=canvas,
                         phase="down" if i == 0 else "up" if i == n - 1 else "move",
                         x=float(x), y=float(y)) for i, (x, y) in enumerate(zip(xs, ys))]


def ray_stroke(points, view=(0.0, 0.0, -1.0), surface="mesh", stroke=2, distance=10.0, **kw):
    """Rays looking along ``view`` through world points (a camera in front of the face)."""
    v = np.asarray(view, dtype=float)
    n = len(points)
    return [StrokeSample(t=i / 240, stroke=stroke, surface=surface,
                         phase="down" if i == 0 else "up" if i == n - 1 else "move",
                         origin=tuple(np.asarray(p) - v * distance), direction=tuple(v), **kw)
            for i, p in enumerate(points)]


def run(session, events):
    pose = None
    for e in events:
        p = session.apply(e)
        pose = p if p is not None else pose
    return pose


def arc(n=12):
    x = np.linspace(0.05, 0.95, n)
    return x, 0.5 + 0.35 * np.sin(x * math.pi)


# ---------------------------------------------------------------- 2D canvas (§4.2.1)
def test_canvas_stroke_xy_exact_and_on_the_surface(session, character, surface_distance):
    tol = 1e-5 * character.scale
    for canvas in character.setup.canvases:
        if tuple(canvas.view) != (0.0, 0.0, -1.0):
            continue
        session.reset()
        xs, ys = arc()
        pose = run(session, canvas_stroke(canvas.name, xs, ys))
        assert pose.changed == (canvas.region,)
        m = session.regions[canvas.region]
        j = pose.positions[m.joints]
        ep = session.curve(canvas.region).edit_points[m.drive]
        b = session.deformation_space(canvas.region)
        a, f = mapping.affine_map([0, 0], [1, 1], b[0, :2], b[1, :2])
        np.testing.assert_array_equal(j[:, :2], ep * a + f)          # x, y exactly as mapped
        hit = surface_distance(j) < tol
        # where the ray along the view misses (outside the silhouette) the joint keeps its rest depth
        assert hit.all() or np.array_equal(j[~hit, 2], m.rest[~hit, 2])
        assert hit.mean() >= 0.5, canvas.name


def test_side_canvas_sets_depth_plane_coordinates(session, character, surface_distance):
    side = [c for c in character.setup.canvases if abs(c.view[0]) == 1.0]
    assert side, "both characters' setups have the jaw's side canvas"
    c = side[0]
    pose = run(session, canvas_stroke(c.name, np.linspace(0.2, 0.8, 8), np.full(8, 0.6)))
    m = session.regions[c.region]
    j = pose.positions[m.joints]
    frame = mapping.CanvasFrame(c.view, c.up)
    a, f = frame.map_coefficients(session.deformation_space(c.region))
    ep = session.curve(c.region).edit_points[m.drive]
    np.testing.assert_allclose(frame.to_frame(j)[:, :2], ep * a + f, rtol=0, atol=1e-12)
    hit = surface_distance(j) < 1e-5 * character.scale
    # a ray that misses (in front of the nose tip) leaves the joint at its rest depth
    np.testing.assert_allclose(frame.to_frame(j[~hit])[:, 2], frame.to_frame(m.rest[~hit])[:, 2])
    assert hit.any()


def test_live_feedback_every_sample(session, character):
    c = character.setup.canvases[0]
    xs, ys = arc(10)
    poses = [session.apply(e) for e in canvas_stroke(c.name, xs, ys)]
    assert poses[0] is None                       # one sample: nothing to map yet
    assert all(p is not None for p in poses[1:])
    assert not np.array_equal(poses[1].positions, poses[-1].positions)


def test_set_displacement_updates_pose_at_once(session, character):
    c = next(c for c in character.setup.canvases if c.region == "brow_l")
    run(session, canvas_stroke(c.name, [0.0, 0.5, 1.0], [1.0, 1.0, 1.0]))
    m = session.regions["brow_l"]
    before = session.positions[m.joints]
    d = session.displacement("brow_l") + np.array([0.0, 0.1, 0.0]) * character.scale
    pose = session.apply(Command(t=1.0, command="set_displacement", args={"region": "brow_l", "d": tuple(d)}))
    assert pose.changed == ("brow_l",)
    after = pose.positions[m.joints]
    b = session.deformation_space("brow_l")
    np.testing.assert_array_equal(after[:, 1], np.full(3, b[1, 1]))  # y = 1 maps to b_1
    assert after[0, 1] > before[0, 1]


def test_move_edit_point_moves_its_joint_and_reshapes_the_curve(session, character):
    c = next(c for c in character.setup.canvases if c.region == "lip_upper")
    run(session, canvas_stroke(c.name, np.linspace(0, 1, 9), np.full(9, 0.5)))
    m = session.regions["lip_upper"]
    pose = session.apply(Command(t=1.0, command="move_edit_point",
                                 args={"region": "lip_upper", "index": 1, "x": 0.5, "y": 0.9}))
    curve = session.curve("lip_upper")
    np.testing.assert_array_equal(curve.edit_points[1], [0.5, 0.9])
    b = session.deformation_space("lip_upper")
    assert pose.positions[m.joints[1], 1] == pytest.approx(b[0, 1] + 0.9 * (b[1, 1] - b[0, 1]), abs=1e-12)
    assert curve.evaluate(0.5)[1] > 0.5                       # the curve bends up towards it


def test_reorientation(character, caster):
    c = next(c for c in character.setup.canvases if c.region == "brow_r")
    xs, ys = np.linspace(0.1, 0.9, 8), np.linspace(0.2, 0.8, 8)
    fwd = run(PosingSession(character, PAPER, caster=caster), canvas_stroke(c.name, xs, ys))
    back = run(PosingSession(character, PAPER, caster=caster), canvas_stroke(c.name, xs[::-1], ys[::-1]))
    np.testing.assert_array_equal(fwd.positions, back.positions)
    off = PosingSession(character, replace(PAPER, reorient=False), caster=caster)
    raw = run(off, canvas_stroke(c.name, xs[::-1], ys[::-1]))
    m = off.regions["brow_r"]
    np.testing.assert_array_equal(raw.positions[m.joints], fwd.positions[m.joints][::-1])


def test_partial_redraw_replaces_only_that_part(session, character):
    c = next(c for c in character.setup.canvases if c.region == "lip_lower")
    run(session, canvas_stroke(c.name, np.linspace(0, 1, 21), np.full(21, 0.5)))
    first = session.curve("lip_lower").edit_points.copy()
    # from near the old curve's 30 % to near its 70 %, dipping down in between
    xs = np.linspace(0.3, 0.7, 9)
    ys = 0.5 - 0.3 * np.sin((xs - 0.3) / 0.4 * math.pi)
    run(session, canvas_stroke(c.name, xs, ys, stroke=7))
    ep = session.curve("lip_lower").edit_points
    np.testing.assert_array_equal(ep[[0, 2]], first[[0, 2]])       # ends untouched
    assert ep[1, 1] < 0.3                                            # the middle follows the dip


def test_full_redraw_when_stroke_is_far(session, character):
    c = next(c for c in character.setup.canvases if c.region == "lip_lower")
    run(session, canvas_stroke(c.name, np.linspace(0, 1, 5), np.full(5, 0.5)))
    run(session, canvas_stroke(c.name, np.linspace(0, 1, 5), np.full(5, 0.9), stroke=8))
    np.testing.assert_allclose(session.curve("lip_lower").edit_points[:, 1], 0.9)


# ---------------------------------------------------------------- the mesh (§4.1)
def region_line(character, region, n=10, lift=0.0):
    """World points along a region's rest joints (first to last), a little above them."""
    m_idx = character.region_joint_indices(region)
    rest = character.rig.rest_positions[m_idx]
    a, b = rest[0], rest[-1]
    if len(rest) == 1:
        a, b = rest[0] - [0.02 * character.scale, 0, 0], rest[0] + [0.02 * character.scale, 0, 0]
    t = np.linspace(0, 1, n)[:, None]
    return a + (b - a) * t + np.array([0, lift * character.scale, 0])


def test_mesh_stroke_joints_on_the_surface(session, character, surface_distance):
    tol = 1e-5 * character.scale
    for region in ("brow_l", "lip_upper", "jaw", "cheek_r"):
        session.reset()
        pts = region_line(character, region, lift=0.01)
        pose = run(session, ray_stroke(pts))
        assert pose.changed == (region,), region              # nearest joint to s_0 picks it
        j = pose.positions[session.regions[region].joints]
        assert (surface_distance(j) < tol).all(), region
        assert session.region_surface(region) == "mesh"


def test_mesh_stroke_casts_only_new_work_per_sample(session, character):
    counts = []
    caster = session.caster
    scene = caster._scene

    class Counting:                         # every ray that reaches embree
        def run(self, o, d, *a, **k):
            counts[-1] += len(o)
            return scene.run(o, d, *a, **k)
    caster._scene = Counting()
    try:
        for e in ray_stroke(region_line(character, "brow_r", n=40, lift=0.01)):
            counts.append(0)
            session.apply(e)
    finally:
        caster._scene = scene
    k = session.regions["brow_r"].count
    assert max(counts) == 1 + k            # the new sample + the edit points, never the whole stroke


def test_mesh_stroke_leaving_the_mesh_makes_a_billboard(session, character):
    m = session.regions["jaw"]
    start = m.rest[0]
    pts = start + np.linspace(0, 1, 12)[:, None] * np.array([0, -0.6, 0]) * character.scale
    pose = run(session, ray_stroke(pts))
    assert pose.changed == ("jaw",)
    assert session.region_surface("jaw") == "billboard"


# ---------------------------------------------------------------- billboards (§4.2.2)
def test_billboard_parallel_move_tangent_step_and_displacement_vector(session, character, surface_distance):
    tol = 1e-5 * character.scale
    m = session.regions["nose"]
    side_view = np.array([-1.0, 0.0, 0.0])               # seen from the character's left
    centre = (m.box[0] + m.box[1]) / 2
    bb = Billboard(point=tuple(centre), normal=tuple(-side_view))
    pts = centre + np.linspace(-1, 1, 8)[:, None] * np.array([0.0, 0.03, 0.01]) * character.scale
    first = run(session, ray_stroke(pts, view=side_view, surface="billboard", billboard=bb, region="nose"))
    j1 = first.positions[m.joints]
    assert (surface_distance(j1) < tol).all()            # the tangent step puts them on R_m
    # before the tangent step the mapped joints moved parallel to the billboard
    st = session.region_state("nose")
    box = session.deformation_space("nose")
    on_plane = st.billboard.map_to_box(st.edit_points[m.drive], box, m.rest)
    np.testing.assert_allclose((on_plane - m.rest) @ st.billboard.normal, 0, atol=1e-12)
    # a further curve moves the whole region by the difference of the middle edit points
    shift = np.array([0.0, 0.0, 0.05]) * character.scale
    second = run(session, ray_stroke(pts + shift, view=side_view, surface="billboard", region="nose",
                                     stroke=3))
    j2 = second.positions[m.joints]
    np.testing.assert_allclose(j2 - j1, np.broadcast_to(shift, j1.shape), atol=1e-9)


# ---------------------------------------------------------------- rejections
def _assert_rejected(session, events, reason):
    before = session.positions
    with pytest.raises(StrokeError, match=reason) as e:
        for ev in events:
            session.apply(ev)
    assert e.value.stroke == events[0].stroke
    np.testing.assert_array_equal(session.positions, before)


def test_rejected_strokes_leave_the_pose(session, character):
    c = character.setup.canvases[0]
    run(session, canvas_stroke(c.name, *arc()))             # some pose to keep
    one = [StrokeSample(t=0, stroke=11, phase="up", surface="canvas", canvas=c.name, x=0.5, y=0.5)]
    _assert_rejected(session, one, "under 2 samples")
    _assert_rejected(session, canvas_stroke(c.name, [0.4, 0.4, 0.4], [0.5, 0.5, 0.5], stroke=12), "zero length")
    _assert_rejected(session, canvas_stroke(c.name, [0.1, 0.2, float("nan")], [0.5, 0.5, 0.5], stroke=13),
                     "non-finite")
    _assert_rejected(session, canvas_stroke(c.name, [1.5, 1.6, 1.7], [1.5, 1.5, 1.5], stroke=14),
                     "wholly off the canvas")
    far = np.full((5, 3), 10.0 * character.scale) + np.arange(5)[:, None]
    _assert_rejected(session, ray_stroke(far, stroke=15), "wholly off the surface")
    with pytest.raises(RegionError, match="unknown region"):
        session.apply(Command(t=0, command="clear_region", args={"region": "tail"}))


def test_cancel_restores_the_region(session, character):
    c = character.setup.canvases[0]
    before = session.positions
    evs = canvas_stroke(c.name, *arc(6))[:-1]
    for e in evs:
        session.apply(e)
    assert not np.array_equal(session.positions, before)
    session.apply(StrokeSample(t=1, stroke=1, phase="cancel", surface="canvas", canvas=c.name, x=0, y=0))
    np.testing.assert_array_equal(session.positions, before)


# ---------------------------------------------------------------- state, skinning, determinism
def test_state_round_trip_and_determinism(character, caster):
    def pose_some(s):
        for i, c in enumerate(character.setup.canvases[:6]):
            run(s, canvas_stroke(c.name, *arc(9), stroke=100 + i))
        run(s, ray_stroke(region_line(character, "jaw", lift=-0.01), stroke=200))
        return s
    a = pose_some(PosingSession(character, caster=caster))
    b = pose_some(PosingSession(character, caster=caster))
    assert a.positions.tobytes() == b.positions.tobytes()
    c = PosingSession(character, caster=caster)
    c.load_state(a.state())
    np.testing.assert_allclose(c.positions, a.positions, rtol=0, atol=1e-9 * character.scale)


def test_skinning_follows_joints_and_rest_mesh_never_changes(session, character):
    rest_vertices = character.vertices.copy()
    np.testing.assert_allclose(skin(character, character.rig.rest_positions), character.vertices, atol=1e-12)
    c = next(c for c in character.setup.canvases if c.region == "jaw")
    pose = run(session, canvas_stroke(c.name, [0.5, 0.5, 0.5], [0.6, 0.3, 0.0]))
    active = skin(character, pose.positions)
    moved = np.linalg.norm(active - character.vertices, axis=1)
    assert moved.max() > 0
    np.testing.assert_array_equal(character.vertices, rest_vertices)
    np.testing.assert_array_equal(session.caster.vertices, rest_vertices)


def test_saved_poses_and_keys(session, character):
    c = character.setup.canvases[0]
    run(session, canvas_stroke(c.name, *arc()))
    posed = session.positions
    assert session.apply(Command(t=1, command="save_pose", args={"name": "smile"})) is None
    session.apply(Command(t=2, command="set_key", args={"time": 0.5}))
    session.apply(Command(t=3, command="reset"))
    assert not np.array_equal(session.positions, posed)
    session.apply(Command(t=4, command="load_pose", args={"name": "smile"}))
    np.testing.assert_allclose(session.positions, posed, atol=1e-12)
    assert 0.5 in session.keys
    with pytest.raises(RegionError, match="unknown pose"):
        session.apply(Command(t=5, command="load_pose", args={"name": "frown"}))


def test_retarget_copies_the_changed_regions_onto_a_follower(character, caster):
    from characters import load_character
    driver, follower = PosingSession(character, caster=caster), PosingSession(load_character("default"))
    c = next(c for c in character.setup.canvases if c.region == "brow_l")
    out = []
    for e in canvas_stroke(c.name, *arc()):
        pose = driver.apply(e)
        if pose is not None:
            out.append(retarget(driver, follower, pose.changed))
    assert out and all(p.changed == ("brow_l",) for p in out)
    np.testing.assert_allclose(follower.curve("brow_l").edit_points, driver.curve("brow_l").edit_points)
    np.testing.assert_array_equal(out[-1].positions, follower.positions)
    moved = follower.regions["brow_l"].joints
    assert not np.allclose(follower.positions[moved], follower.character.rig.rest_positions[moved])


def test_retarget_onto_a_follower_without_the_region_leaves_it_and_gives_no_pose(character, caster):
    """The documented rule for a follower that shares none of the changed regions."""
    from dataclasses import replace
    from characters import load_character
    other = load_character("default")
    keep = [r for r in other.setup.regions if r.name != "brow_l"]
    setup = replace(other.setup, regions=keep,
                    canvases=[cv for cv in other.setup.canvases if cv.region != "brow_l"])
    follower = PosingSession(replace(other, setup=setup))
    driver = PosingSession(character, caster=caster)
    c = next(c for c in character.setup.canvases if c.region == "brow_l")
    before = follower.positions
    for e in canvas_stroke(c.name, *arc()):
        pose = driver.apply(e)
        if pose is not None:
            assert retarget(driver, follower, pose.changed) is None
    np.testing.assert_array_equal(follower.positions, before)


def test_live_strokes_are_bounded(session, character):
    from core.posing import MAX_LIVE_STROKES
    c = character.setup.canvases[0]
    for i in range(MAX_LIVE_STROKES + 10):        # strokes that never end
        session.apply(StrokeSample(t=i, stroke=1000 + i, phase="down", surface="canvas",
                                   canvas=c.name, x=0.5, y=0.5))
    assert len(session._active) == MAX_LIVE_STROKES
    assert ("default", 1000) not in session._active                      # the oldest went first
    assert ("default", 1000 + MAX_LIVE_STROKES + 9) in session._active


def test_live_strokes_are_bounded_per_source(session, character):
    """64+ pen-downs from one source drop that source's oldest strokes, never another's."""
    from core.posing import MAX_LIVE_STROKES
    c = character.setup.canvases[0]
    session.apply(StrokeSample(t=0, stroke=1, phase="down", surface="canvas", canvas=c.name, x=0.5, y=0.5,
                               source="A"))
    for i in range(MAX_LIVE_STROKES + 10):
        session.apply(StrokeSample(t=i, stroke=1000 + i, phase="down", surface="canvas", canvas=c.name,
                                   x=0.5, y=0.5, source="B"))
    assert ("A", 1) in session._active
    assert sum(1 for k in session._active if k[0] == "B") == MAX_LIVE_STROKES


# ---------------------------------------------------------------- session options beyond the paper

def _brow_canvas(character):
    return next(c for c in character.setup.canvases if c.region == "brow_l")


def _uneven_stroke():
    """A slow start (dense samples) then a fast finish, left to right, arched."""
    x = np.concatenate([np.linspace(0.05, 0.3, 20), np.linspace(0.35, 0.95, 4)])
    return x, 0.5 + 0.35 * np.sin(x * math.pi)


def test_session_arc_length_option_spaces_edit_points_along_the_stroke(character, caster):
    c = _brow_canvas(character)
    x, y = _uneven_stroke()
    samples = np.stack([x, y], axis=1)
    paper = PosingSession(character, caster=caster)
    even = PosingSession(character, SessionOptions(arc_length=True), caster=caster)
    run(paper, canvas_stroke(c.name, x, y))
    run(even, canvas_stroke(c.name, x, y))
    k = paper.regions["brow_l"].count
    np.testing.assert_array_equal(paper.curve("brow_l").edit_points, st.edit_points(samples, k))
    np.testing.assert_allclose(even.curve("brow_l").edit_points, st.lerp(samples, st.edit_point_indices(samples, k, arc_length=True)),
                               rtol=0, atol=1e-15)
    gaps = np.linalg.norm(np.diff(even.curve("brow_l").edit_points, axis=0), axis=1)
    assert gaps.max() - gaps.min() < 0.1 * gaps.mean()          # evenly spaced along the stroke
    assert not np.allclose(paper.positions, even.positions)


def test_session_one_euro_option_filters_the_samples(character, caster):
    c = _brow_canvas(character)
    x, y = arc(40)
    rng = np.random.default_rng(3)
    y = np.clip(y + rng.normal(0, 0.02, len(y)), 0, 1)
    params = (1.0, 0.007, 1.0)
    plain = PosingSession(character, caster=caster)
    smooth = PosingSession(character, SessionOptions(one_euro=params), caster=caster)
    events = canvas_stroke(c.name, x, y)
    run(plain, events)
    run(smooth, events)
    f = st.OneEuroFilter(*params)                     # the filter by hand, on the same samples
    filtered = np.array([f(e.t, (e.x, e.y)) for e in events])
    k = smooth.regions["brow_l"].count
    np.testing.assert_array_equal(smooth.curve("brow_l").edit_points, st.edit_points(filtered, k))
    assert not np.allclose(plain.curve("brow_l").edit_points, smooth.curve("brow_l").edit_points)
