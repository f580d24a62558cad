"""The per-sample paths run on Python floats (numpy's per-call cost dominates a handful of
points); these tests hold them to the numpy formulas bit for bit, so they are optimisations
and not a second mapping."""
from __future__ import annotations

import numpy as np
import pytest

from core import mapping
from core.events import StrokeSample
from core.mapping import CanvasFrame
from core.reference import edit_points as partial_reference
from core.posing import PosingSession
from core.stroke import lerp


@pytest.fixture(scope="module")
def session(default_character):
    return PosingSession(default_character)


def _numpy_canvas_to_joints(caster, frame, a, f, xy, rest_depth, near):
    """§4.2.1 in numpy, as the project computed it before the Python-float path."""
    inplane = (xy * a + f) @ frame.basis[:2]
    o = inplane + frame.view * near
    d32 = np.tile(frame.view.astype(np.float32), (len(o), 1))
    prim = caster._scene.run(o.astype(np.float32), d32)
    with np.errstate(divide="ignore", invalid="ignore"):
        nd = caster.face_normals @ frame.view
        coeff_a = np.where(nd[:, None] != 0, caster.face_normals / nd[:, None], np.nan)
        coeff_b = np.where(nd != 0, caster._plane / nd, np.nan)
    t = coeff_b[prim] - (coeff_a[prim] * o).sum(axis=1)
    t[prim < 0] = np.nan
    depth = np.where(np.isnan(t), rest_depth, near + t)
    return inplane + depth[:, None] * frame.view


@pytest.mark.parametrize("tilted", [False, True])
def test_canvas_to_joints_is_the_numpy_formula_bit_for_bit(session, tilted):
    rng = np.random.default_rng(7)
    for m in session.regions.values():
        for canvas in session.character.setup.canvases:
            frame = session.frame(canvas.name)
            if tilted:         # a frame whose axes are not coordinate axes: the matrix-product path
                frame = CanvasFrame(frame.view + [0.1, 0.2, 0.0], frame.up + [0.0, 0.0, 0.3])
                frame = CanvasFrame(frame.view / np.linalg.norm(frame.view), frame.up / np.linalg.norm(frame.up))
            a, f = frame.map_coefficients(session.deformation_space(m.name))
            xy = rng.uniform(0, 1, (len(m.joints), 2))
            xy[0] = 0.5                               # B centred on the symmetry plane: exact zeros
            rest_depth = m.rest @ frame.view
            got = mapping.canvas_to_joints(session.caster, frame, a, f, xy, rest_depth, session.near)
            want = _numpy_canvas_to_joints(session.caster, frame, a, f, xy, rest_depth, session.near)
            assert got.tobytes() == want.tobytes(), (m.name, canvas.name)
            rows = mapping.canvas_to_joints(session.caster, frame, a.tolist(), f.tolist(), xy.tolist(),
                                            rest_depth.tolist(), session.near)
            assert rows.tobytes() == want.tobytes()


def test_compiled_casts_are_cast(session):
    """The per-sample casts (``cast_back``, ``cast_between``: core.kernels) and ``cast_floats``
    give :meth:`RayCaster.cast`'s hits bit for bit, and their fallback where it misses."""
    rng = np.random.default_rng(3)
    caster = session.caster
    lo, hi = caster.bounds
    o = rng.uniform(lo, hi, (500, 3)) + [0, 0, 2 * session.scale]
    d = rng.normal([0, 0, -1], 0.3, (500, 3))
    d[:5] = [1.0, 0.0, 0.0]                            # misses
    p, faces = caster.cast(o, d)
    hit = faces >= 0
    assert 0 < hit.sum() < len(faces)
    want = np.where(hit[:, None], p, o)                # a miss keeps its point
    assert caster.cast_back(o, -d, 0.0).tobytes() == want.tobytes()
    rays = np.ascontiguousarray(np.hstack([o, d]))
    idx = np.arange(len(o) - 1, dtype=np.float64)      # whole indices: each sample's own ray
    between = caster.cast_between(rays, o, len(o), idx)
    assert between.tobytes() == want[:-1].tobytes()
    for i in range(20):
        q, f = caster.cast_floats(tuple(map(float, o[i])), tuple(map(float, d[i])))
        assert f == faces[i] and (q is None if f < 0 else np.array(q).tobytes() == p[i].tobytes())


def test_mesh_edit_points_per_sample_are_the_array_path(session, default_character):
    """Every sample of a mesh stroke: the compiled eq. 1 + casts (the edit points the stroke
    keeps, ``mapping.MeshPlacement.joints_of_stroke``) are eq. 1 on the sample arrays + the
    array ray cast, bit for bit."""
    m = session.regions["lip_lower"]
    a, b = m.rest[0], m.rest[-1]
    n, checked = 30, 0
    for reverse in (False, True):
        session.reset()
        ends = (b, a) if reverse else (a, b)
        for i in range(n):
            p = ends[0] + (ends[1] - ends[0]) * i / (n - 1) + [0, 0.003 * np.sin(i / 4), 0]
            session.apply(StrokeSample(t=i / 240, stroke=1 + reverse, surface="mesh",
                                       phase="down" if i == 0 else "up" if i == n - 1 else "move",
                                       origin=(float(p[0]), float(p[1]), float(p[2]) + 1.0),
                                       direction=(0.0, 0.0, -1.0)))
            active = session._active.get(("default", 1 + reverse))
            if active is None or active.samples.n < 2:
                continue
            checked += 1
            rows = np.array(active._rows[2])           # what this sample computed

            def cast_at(idx):
                rays = lerp(active.rays.view, idx)
                q, faces = session.caster.cast(rays[:, :3], rays[:, 3:])
                near = active.samples.view[np.minimum(np.rint(idx).astype(np.intp), active.samples.n - 1)]
                return np.where((faces >= 0)[:, None], q, near)
            want = active._full_edit_points(session, active.samples.view, cast_at)
            assert rows.tobytes() == want.tobytes(), i
        assert session.region_surface("lip_lower") == "mesh"
    assert checked == 2 * (n - 2)


def _variants(rng):
    """Canvas sample maps: plain ones, and each field in turn bent to an edge case."""
    base = {"kind": "sample", "t": 0.5, "stroke": 3, "phase": "move", "surface": "canvas",
            "canvas": "brow_l", "x": 0.3, "y": 0.6, "character": "lps", "source": "tablet-3"}
    odd = {"t": [0, 0.0, -0.0, -1e-9, 1e308, float("inf"), float("nan"), True, "1", None, 2**70],
           "stroke": [0, -1, 2**63 - 1, 2**63, -2**63, -2**63 - 1, 1.0, 1.5, True, None, "3"],
           "phase": ["down", "up", "cancel", "hover", "", None, 1],
           "canvas": ["", "x" * 128, "x" * 129, None, 3, "jaw"],
           "x": [-1.0, 2.0, -1.0000001, 2.0000001, 0, 1, float("nan"), None, "0.5", True],
           "y": [-1.0, 2.0, 2.5, 0, float("inf"), None],
           "character": [None, "", "x" * 128, "x" * 129, 5, "default"],
           "source": [None, "", "y" * 129, b"s", "pen"],
           "pressure": [None, 0.0, 1.0, 1.5, -0.1, 0, 1, float("nan"), "1"],
           "tilt_x": [None, -90.0, 90.0, 90.5, 45, "0"], "tilt_y": [None, 0.0, -91.0, 12],
           "layout": [None, False, True, 0, 1, "yes"], "extra": [1, None, {"a": 1}],
           "n": [None, 0, 7, -1, 2**63 - 1, 2**63, 1.0, 2.5, True, "1"]}
    yield base
    for key, values in odd.items():
        for v in values:
            d = dict(base)
            d[key] = v
            yield d
    for _ in range(300):            # a few fields bent at once
        d = dict(base)
        for key in rng.choice(list(odd), size=3, replace=False):
            values = odd[key]
            d[key] = values[rng.integers(len(values))]
        yield d


def test_cumulative_length_is_the_numpy_formula_bit_for_bit():
    from core import kernels
    rng = np.random.default_rng(3)
    for d in (2, 3):
        pts = rng.normal(size=(301, d)) * 10.0 ** rng.integers(-6, 3, size=(301, 1))
        pts[5] = pts[4]                               # a zero-length segment
        got = np.empty(len(pts))
        kernels.cumulative_length(pts, got)
        want = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        assert got.tobytes() == want.tobytes()


_bisect_arc_length_index = partial_reference.arc_length_index


def test_arc_length_index_is_the_bisection_bit_for_bit():
    from core import kernels
    rng = np.random.default_rng(5)
    for n in (2, 3, 7, 64, 200):
        seg = rng.exponential(size=n - 1) * (rng.random(n - 1) > 0.2)   # zero-length segments too
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        for f in np.concatenate([[0.0, 1.0, 0.5], rng.random(40)]).tolist():
            assert kernels.arc_length_index(cum, n, f) == _bisect_arc_length_index(cum, n, f), (n, f)
        zero = np.zeros(n)
        assert kernels.arc_length_index(zero, n, 0.25) == 0.25 * (n - 1)


def _reference_partial(dense, frac, ep_frac, old_ep, samples, n, cum, p_start, tol):
    """``core.reference.edit_points.partial_points`` (None: a full redraw)."""
    return partial_reference.partial_points(dense, frac, ep_frac, old_ep, samples, n, cum, p_start, tol)


def test_partial_points_are_the_reference_bit_for_bit():
    """The compiled partial redraw (``core.kernels.partial_points``) on random old curves
    and strokes, 2D and 3D, forward and backward, near and far."""
    from core import kernels
    from core.surfaces import _OldCurve
    rng = np.random.default_rng(9)
    placed = full = 0
    for trial in range(300):
        d, k = (2, 3)[trial % 2], int(rng.integers(3, 8))
        old = _OldCurve(np.cumsum(rng.normal(size=(k, d)), axis=0))
        n = int(rng.integers(2, 40))
        a, b = sorted(rng.integers(0, len(old.dense), 2))
        path = old.dense[np.linspace(a, b, n).astype(int)][:: 1 if trial % 3 else -1]
        samples = np.zeros((64, d))
        samples[:n] = path + rng.normal(scale=0.05, size=path.shape)
        cum = np.zeros(64)
        cum[1:n] = np.cumsum(np.sqrt(((samples[1:n] - samples[:n - 1]) ** 2).sum(axis=1)))
        p_start = float(old.frac[int(np.argmin(((old.dense - samples[0]) ** 2).sum(axis=1)))])
        tol = float(rng.choice([0.01, 0.2, 1.0]))
        ep = np.empty_like(old.edit_points)
        got = kernels.partial_points(old.dense, old.frac, old.ep_frac, old.edit_points, old.inside, old.idx,
                                     samples, n, cum, p_start, tol, ep)
        want = _reference_partial(old.dense, old.frac, old.ep_frac, old.edit_points, samples, n, cum, p_start, tol)
        assert got == (want is not None), trial
        if got:
            placed += 1
            assert ep.tobytes() == want.tobytes(), trial
        else:
            full += 1
        if d == 2:                   # the canvas kernels' packed curve: the same edit points
            packed_ep = np.empty_like(ep)
            how = kernels.stroke_points_2d(*old.packed, True, p_start, tol, samples, n, cum, np.zeros(0), False,
                                           packed_ep)
            assert how == (1 if got else 0), trial
            if got:
                assert packed_ep.tobytes() == ep.tobytes(), trial
    assert placed > 50 and full > 50
    wrong = np.empty((old.edit_points.shape[0] + 1, old.edit_points.shape[1]))   # never read past the old curve
    assert not kernels.partial_points(old.dense, old.frac, old.ep_frac, old.edit_points, old.inside, old.idx,
                                      samples, n, cum, p_start, 10.0, wrong)


def test_packed_constants_unpack_to_what_was_packed():
    from core import kernels
    rng = np.random.default_rng(2)
    for t, limited in ((1, False), (3, True), (5, True)):
        parts = (rng.random(4), np.array([2, 0, 1]), rng.random(3), rng.random(3), rng.random(3), -7.5,
                 rng.random(t), limited, rng.random((t if limited else 0, 3)), rng.random(t if limited else 0),
                 rng.random(t - 1 if limited else 0), 0.3 if limited else np.inf)
        af, col_r, col_b, view, front, near, rest_depth, lim, rest, jr, allowed, reach = parts
        pf, pi = kernels.pack_canvas(af, col_r, col_b, view, front, near, rest_depth, lim, rest, jr, allowed, reach)
        got = kernels.unpack_canvas(pf, pi)
        for want, have in zip(parts, got):
            assert np.array_equal(np.asarray(want), np.asarray(have)) and np.shape(want) == np.shape(have)
    for d in (2, 3):
        dense, frac, ep_frac, ep = rng.random((33, d)), rng.random(33), rng.random(3), rng.random((3, d))
        got = kernels.unpack_curve(*kernels.pack_curve(dense, frac, ep_frac, ep))
        for want, have in zip((dense, frac, ep_frac, ep), got[:4]):
            assert have.tobytes() == want.tobytes() and have.shape == want.shape
        assert got[4].shape == got[5].shape == (3,)


def test_plain_canvas_samples_are_built_as_the_full_rules_build_them():
    """``event_from_dict``'s fast path for plain canvas samples accepts exactly what the full
    field-by-field rules accept and builds the same StrokeSample (values and types)."""
    from core import events
    from core.errors import EventError
    rng = np.random.default_rng(11)
    fast_taken = 0
    for d in _variants(rng):
        fast = events._plain_canvas_sample(d)
        try:
            full = events._checked_event(d)
        except EventError:
            assert fast is None, d
            continue
        if fast is None:
            continue                         # left to the full rules: fine
        fast_taken += 1
        assert fast == full, d
        for f in events._SAMPLE_FIELDS:      # every field, ``n`` too (left out of ==)
            assert getattr(fast, f) == getattr(full, f) and type(getattr(fast, f)) is type(getattr(full, f)), (f, d)
    assert fast_taken > 50


def test_partial_indices_are_the_reference():
    """Which edit points a partial redraw moves and where (``core.kernels.partial_indices``):
    the reference's numbers and indices, bit for bit, on strokes forward and backward, ending
    near and far, spanning part of the old curve, none of it, and all of it."""
    from core import kernels
    from core.surfaces import _OldCurve
    rng = np.random.default_rng(19)
    seen = {"partial": 0, "full": 0, "none moved": 0}
    for trial in range(600):
        d, k = (2, 3)[trial % 2], int(rng.integers(3, 8))
        old = _OldCurve(np.cumsum(rng.normal(size=(k, d)), axis=0))
        n = int(rng.integers(2, 40))
        a, b = sorted(rng.integers(0, len(old.dense), 2))
        if trial % 9 == 0:
            a, b = 0, len(old.dense) - 1                          # all of it: a full redraw
        path = old.dense[np.linspace(a, b, n).astype(int)][:: 1 if trial % 3 else -1]
        samples = np.zeros((64, d))
        samples[:n] = path + rng.normal(scale=0.02, size=path.shape)
        cum = np.zeros(64)
        cum[1:n] = np.cumsum(np.sqrt(((samples[1:n] - samples[:n - 1]) ** 2).sum(axis=1)))
        p_start = float(old.frac[int(np.argmin(((old.dense - samples[0]) ** 2).sum(axis=1)))])
        tol = float(rng.choice([0.01, 0.2, 1.0]))
        inside, idx = np.empty(k, dtype=np.int64), np.empty(k)
        c = kernels.partial_indices(old.dense, old.frac, old.ep_frac, inside, idx, samples, n, cum, p_start, tol)
        want = partial_reference.partial_indices(old.dense, old.frac, old.ep_frac, samples, n, cum, p_start, tol)
        assert (c < 0) == (want is None), trial
        if want is None:
            seen["full"] += 1
            continue
        assert inside[:c].tolist() == want[0].tolist() and idx[:c].tobytes() == want[1].tobytes(), trial
        seen["partial" if c else "none moved"] += 1
    assert min(seen.values()) > 5, seen
