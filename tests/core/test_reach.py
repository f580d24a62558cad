"""Regions that cannot tear the mesh (core/reach.py), on the default head."""
import numpy as np
import pytest

from core.deformation import MeshGauge
from core.events import StrokeSample
from core.posing import PosingSession, SessionOptions
from core import reach
from core.reach import SPACING, RegionReach
from core.skinning import skin


def brow_stroke(xs, ys):
    n = len(xs)
    return [StrokeSample(t=i / 240, stroke=1, surface="canvas", canvas="brow_l", x=float(x), y=float(y),
                         phase="down" if i == 0 else "up" if i == n - 1 else "move")
            for i, (x, y) in enumerate(zip(xs, ys))]


def test_a_pose_within_reach_is_returned_unchanged():
    lim = RegionReach(np.array([[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]]), reach=1.0)
    p = np.array([[0.0, 0.2, 0], [1.0, 0.3, 0], [2.0, 0.2, 0]])
    out, factor = lim.limit(p)
    assert out is p and factor == 1.0


def test_bunched_joints_keep_their_spacing_and_far_joints_come_back():
    rest = np.array([[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]])
    lim = RegionReach(rest, reach=0.5)
    bunched = np.array([[0.0, 0, 0], [0.05, 0, 0], [0.1, 0, 0]])   # the first samples of a stroke
    out, factor = lim.limit(bunched)
    assert factor < 1.0
    gaps = np.linalg.norm(np.diff(out, axis=0), axis=1)
    assert np.all(gaps >= (1 - SPACING) - 1e-12)
    assert np.linalg.norm(out - rest, axis=1).max() <= 0.5 + 1e-12


def test_the_start_of_a_stroke_never_folds_the_default_head(default_character):
    """Every live pose of a brow stroke: the first samples bunch the three joints together
    (eq. 1 on a short stroke); within reach the surface neither folds nor tears."""
    ch = default_character
    gauge = MeshGauge(ch.vertices, ch.faces)
    x = np.linspace(0.04, 0.96, 24)
    limited = False
    for options, bound in ((SessionOptions(reach=False), None), (SessionOptions(), 4.0)):
        s = PosingSession(ch, options)
        worst = 0.0
        for e in brow_stroke(x, 0.55 + 0.4 * np.sin(x * np.pi)):
            pose = s.apply(e)
            if pose is not None:
                m = gauge.measure(skin(ch, pose.positions, pose.rotations))
                worst = max(worst, m.max_stretch)
                assert bound is None or m.flips == 0
                limited |= bool(s.limited)
        if bound is None:
            assert worst > 6.0          # the paper's method tears the brow at the stroke's start
        else:
            assert worst <= bound
    assert limited


def test_reach_comes_from_the_weights(default_character):
    s = PosingSession(default_character)
    hinged = {"jaw", "lid_l", "lid_r"}
    down = {name: lim.radius_along([0, -1, 0]) for name, lim in s._limits.items() if name not in hinged}
    assert all(0 < r < default_character.scale for r in down.values())
    assert down["cheek_r"] > down["nose"]         # wide soft cheeks, a tight nose
    # a hinge region's reach is where its joints' arcs go (the turn itself is measured)
    ch = default_character
    for name in hinged:
        arcs = [(ch.rig.rest_positions[ch.rig.index(h.joint)], h.pivot, h.axis, h.limits)
                for h in ch.setup.hinges if h.joint in ch.setup.region(name).joints]
        assert np.array_equal(s._limits[name].directional, reach.arc_reach(arcs))


def test_arc_reach_holds_the_arcs_and_nothing_along_the_axis():
    """The six radii hold every point of the arcs within the ellipsoid (sqrt(3) x the furthest
    reach per axis and side); along the hinge axis nothing is held (inf); octant factors 1."""
    rest, pivot = np.array([0.0, 0.5, 1.0]), np.zeros(3)
    limits = np.radians([-10.0, 60.0])
    d = reach.arc_reach([(rest, pivot, (1.0, 0.0, 0.0), limits)])
    assert d[0] == d[3] == np.inf and np.all(d[6:] == 1.0)
    from core.hinge import HingeModel
    model = HingeModel(0, rest, pivot, (1.0, 0.0, 0.0), limits, [])
    for theta in np.linspace(*limits, 9):
        m = model.at(theta) - rest
        if np.linalg.norm(m) > 0:
            assert reach.radius_along(d, m) >= np.linalg.norm(m) * (1 - 1e-9)
    low = model.at(limits[1]) - rest                      # the lid's lowest point sets -y
    assert np.isclose(d[4], np.sqrt(3.0) * -low[1])


def test_measured_reach_is_where_the_skin_meets_the_targets(default_character):
    """A region moved rigidly to its measured reach along a direction keeps the targets; a
    little further it breaks one (the threshold is exact, not a bound)."""
    ch = default_character
    gauge = MeshGauge(ch.vertices, ch.faces)
    g = ch.region_joint_indices("brow_l")
    per_dir = reach.measured_reach(ch.vertices, ch.faces, ch.weights, [g])[0]
    budget = int(reach.SHARE * len(gauge.edges))
    for d in (1, 4):                                   # up and down
        u = reach.DIRECTIONS[d]
        for s, ok in ((0.999 * per_dir[d], True), (1.01 * per_dir[d], False)):
            p = ch.rig.rest_positions.copy()
            p[g] += s * u
            m = gauge.measure(skin(ch, p))
            holds = (m.flips == 0 and m.max_stretch <= reach.MAX_STRETCH
                     and int((m.stretch > reach.P_STRETCH).sum()) <= budget)
            assert holds == ok, (d, s)


def test_directional_reach_in_the_kernel():
    """The compiled limit scales a displacement onto the per-octant ellipsoid of the six radii."""
    per_dir = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0] + [100.0] * 8)
    directional = reach.directional_reach(per_dir)
    assert np.array_equal(directional[6:], np.ones(8))
    lim = RegionReach(np.zeros((1, 3)), np.inf, directional=directional)
    for u, r in (([0, 1, 0], 2.0), ([0, -1, 0], 5.0), ([-1, 0, 0], 4.0), ([0, 0, 1], 3.0)):
        out, factor = lim.limit(10.0 * np.array([u], dtype=np.float64))
        assert np.allclose(np.linalg.norm(out), r) and np.isclose(factor, r / 10.0)
        assert np.isclose(lim.radius_along(u), r)
    inside = np.array([[0.5, 0.9, 0.0]])
    assert lim.limit(inside)[0] is inside
    tight = reach.directional_reach(np.array([1.0] * 6 + [0.5] * 8))
    assert np.allclose(tight[6:], 0.5)            # the diagonals reach half as far as the sphere
    lim = RegionReach(np.zeros((1, 3)), np.inf, directional=tight)
    out, _ = lim.limit(np.ones((1, 3)))
    assert np.isclose(np.linalg.norm(out), 0.5)


def test_a_hinge_turns_as_far_as_the_skinned_mesh_holds(default_character):
    """The jaw's measured turn keeps the targets; a little further it breaks one (bisection on
    the mesh: the limit is the mesh's, not a bound)."""
    ch = default_character
    h = ch.setup.hinges[0]
    group = [ch.rig.index(h.joint)] + [ch.rig.index(k) for k in h.carries]
    lo, hi = reach.hinge_reach(ch.vertices, ch.faces, ch.weights, group, h.pivot, h.axis, h.limits)
    assert h.limits[0] <= lo <= 0 < hi <= h.limits[1]
    gauge = MeshGauge(ch.vertices, ch.faces)
    budget = int(reach.HINGE_SHARE * len(gauge.edges))
    from core.hinge import HingeModel
    model = HingeModel(group[0], ch.rig.rest_positions[group[0]], h.pivot, h.axis, h.limits, group[1:])
    for theta, ok in ((hi, True), (hi * 1.02 + 1e-4, hi == h.limits[1])):
        p = ch.rig.rest_positions.copy()
        p[group] = model.rotate(theta, p[group])
        q = np.tile([0.0, 0.0, 0.0, 1.0], (len(p), 1))
        q[group] = model.quaternion(theta)
        m = gauge.measure(skin(ch, p, q))
        holds = (m.flips == 0 and m.max_stretch <= reach.MAX_STRETCH
                 and int((m.stretch > reach.P_STRETCH).sum()) <= budget)
        assert holds == ok, theta
