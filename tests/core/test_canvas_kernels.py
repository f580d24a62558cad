"""The canvas kernels (``core.kernels``: a canvas sample's edit points, its in-plane points and
depth rays, its joints) held to readable numpy references, branch by branch, bit for bit.

The references are ``core.reference.canvas`` (the paper's rule written out in numpy, the same
IEEE operations in the same order as the kernel), with the readable reach limit
(``core.reference.reach``, itself held to the kernel in ``test_reach_kernels.py``).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from core import kernels, stroke
from core.reference import canvas as ref
from core.reference import edit_points as partial_reference


# ------------------------------------------------------------------ references
def reference_origins(ep, drive, af, col_r, col_b, view, front, rest_depth, limited, rest, joint_reach, allowed,
                      reach):
    """``core.reference.canvas.canvas_origins`` with the readable reach limit."""
    limit = ref.limit_of(rest, joint_reach, allowed, reach) if limited else None
    return ref.canvas_origins(ep, drive, af, col_r, col_b, view, front, rest_depth, limit)


reference_depths = ref.canvas_depths


reference_points_2d = partial_reference.stroke_points_2d


# ------------------------------------------------------------------ cases
#: (col_r, col_b) of axis-aligned frames: world coordinate j = mapped[col_r[j]] * col_b[j]
#: (0 along the view, which depth fills in)
AXES = [(np.array([0, 1, 0]), np.array([1.0, 1.0, 0.0])),       # a front canvas: x right, y up
        (np.array([0, 1, 0]), np.array([0.0, 1.0, -1.0])),      # a side canvas: -z right, y up
        (np.array([0, 0, 1]), np.array([1.0, 0.0, -1.0]))]      # a top canvas: x right, -z up


def _placement(rng, t, limited, axes, reach=None):
    col_r, col_b = axes
    view = np.zeros(3)
    view[int(np.flatnonzero(col_b == 0)[0])] = rng.choice([-1.0, 1.0])
    near = -float(rng.uniform(1, 3))
    rest_depth = rng.uniform(-0.2, 0.2, t)
    rest = rng.normal(0, 0.1, (t, 3)) if limited else np.zeros((0, 3))
    loose = reach is not None                    # limits so wide that nothing breaks them
    joint_reach = (np.full(t, 1e3) if loose else rng.uniform(0.01, 0.05, t)) if limited else np.zeros(0)
    allowed = (np.full(t - 1, 1e3) if loose else rng.uniform(0.02, 0.08, t - 1)) if limited else np.zeros(0)
    reach = (reach if loose else float(rng.uniform(0.01, 0.1))) if limited else math.inf
    return (rng.uniform(0.5, 2, 2).tolist() + rng.normal(0, 0.1, 2).tolist(), col_r, col_b, view, view * near,
            near, rest_depth, limited, rest, joint_reach, allowed, reach)


@pytest.mark.parametrize("limited, reach", [(False, None), (True, 1e3), (True, None)],
                         ids=["not-limited", "within-the-limits", "limited"])
def test_canvas_origins_are_the_reference_bit_for_bit(limited, reach):
    rng = np.random.default_rng(11)
    factors = []
    for trial in range(60):
        t = int(rng.integers(1, 5))
        k = int(rng.integers(max(3, t), 7))
        axes = AXES[trial % len(AXES)]
        p = _placement(rng, t, limited, axes, reach)
        af, col_r, col_b, view, front, near, rest_depth, lim, rest, joint_reach, allowed, rho = p
        pf, pi = kernels.pack_canvas(np.array(af), col_r, col_b, view, front, near, rest_depth, lim, rest,
                                     joint_reach, allowed, rho)
        ep = rng.uniform(0, 1, (k, 2))
        drive = np.sort(rng.choice(k, size=t, replace=False)).astype(np.int64)
        inplane, origins = np.empty((t, 3)), np.empty((t, 3), dtype=np.float32)
        factor, exact = kernels.canvas_origins(ep, drive, pf, pi, inplane, origins)
        want = reference_origins(ep, drive, np.array(af), col_r, col_b, view, front, rest_depth, lim, rest,
                                 joint_reach, allowed, rho)
        assert inplane.tobytes() == want[0].tobytes(), trial
        assert origins.tobytes() == want[1].tobytes(), trial
        assert (factor, exact) == want[2:], trial
        factors.append(factor)
    if not limited or reach == 1e3:
        assert set(factors) == {1.0}                 # the branch that leaves the points alone
    else:
        assert sum(f < 1.0 for f in factors) > 30    # the branch that limits them, mostly


def test_canvas_depths_are_the_reference_bit_for_bit():
    """Hits, misses, faces seen edge-on (NaN coefficients), and the exact zeros the kernel
    declines unless the points were limited."""
    rng = np.random.default_rng(12)
    faces = 40
    coeff_a = rng.normal(0, 1, (faces, 3))
    coeff_b = rng.normal(0, 1, faces)
    coeff_a[:5], coeff_b[:5] = np.nan, np.nan                      # edge-on faces
    seen = {"hit": 0, "miss": 0, "edge-on": 0, "declined": 0, "exact zero": 0}
    for trial in range(300):
        t = int(rng.integers(1, 6))
        p = _placement(rng, t, False, AXES[trial % len(AXES)])
        af, col_r, col_b, view, front, near, rest_depth = p[:7]
        pf, pi = kernels.pack_canvas(np.array(af), col_r, col_b, view, front, near, rest_depth, *p[7:])
        inplane = rng.normal(0, 0.1, (t, 3)) * np.abs(col_b)          # on the canvas plane (view coordinate 0)
        if trial % 4 == 0:
            inplane[0, int(np.flatnonzero(col_b)[0])] = 0.0           # an exact zero
        prim = rng.integers(-1, faces, t).astype(np.int32)
        exact = trial % 3 == 0
        out = np.empty((t, 3))
        ok = kernels.canvas_depths(prim, coeff_a, coeff_b, inplane, pf, pi, exact, out)
        want = reference_depths(prim, coeff_a, coeff_b, inplane, view, front, near, rest_depth, exact)
        assert ok == (want is not None), trial
        if want is None:
            seen["declined"] += 1
            continue
        assert out.tobytes() == want.tobytes(), trial
        seen["hit"] += int((prim >= 5).sum())
        seen["edge-on"] += int(((prim >= 0) & (prim < 5)).sum())
        seen["miss"] += int((prim < 0).sum())
        seen["exact zero"] += int(exact and (inplane == 0.0).any())
    assert min(seen.values()) > 0, seen


def _old_curve(rng, k=5):
    dense = np.cumsum(rng.uniform(0.0, 0.02, (64, 2)), axis=0) + rng.uniform(0.2, 0.4, 2)
    seg = np.linalg.norm(np.diff(dense, axis=0), axis=1)
    frac = np.concatenate([[0.0], np.cumsum(seg)]) / seg.sum()
    ep_frac = np.linspace(0.0, 1.0, k)
    edit_points = dense[np.searchsorted(frac, ep_frac).clip(0, len(dense) - 1)]
    return dense, frac, ep_frac, edit_points


def test_stroke_points_2d_is_the_reference_bit_for_bit():
    """Every branch of a canvas stroke's edit points: a partial redraw, a start near the old
    curve that is not one (a full redraw), eq. 1 in order and read backwards, and neither
    (the arc-length rule's turn)."""
    rng = np.random.default_rng(13)
    seen = {0: 0, 1: 0, 2: 0, "reversed": 0, "near, not partial": 0}
    for trial in range(400):
        old = _old_curve(rng)
        dense, frac = old[0], old[1]
        k = len(old[2])
        cf, ci = kernels.pack_curve(*old)
        near_start = trial % 2 == 0
        i0, i1 = sorted(rng.choice(len(dense), 2, replace=False))
        if trial % 4 == 0:
            i0, i1 = i1, i0                                          # drawn back along the curve
        n = int(rng.integers(2, 30))
        samples = np.linspace(dense[i0], dense[i1], n) + rng.normal(0, 0.002, (n, 2))
        if trial % 8 == 1:
            samples[-1] += 0.5                                       # ends far from the old curve
        samples = np.vstack([samples, np.zeros((3, 2))])             # rows past n: never read
        cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(samples[:n], axis=0), axis=1))])
        expected = [np.zeros(0), rng.normal(0, 1, 2), samples[0] - samples[n - 1]][trial % 3]
        eq1 = trial % 5 != 0
        p_start, tol = float(frac[i0]), 0.01
        ep = np.empty((k, 2))
        how = kernels.stroke_points_2d(cf, ci, near_start, p_start, tol, samples, n, cum, expected, eq1, ep)
        want_how, want = reference_points_2d(old, near_start, p_start, tol, samples, n, cum, expected, eq1, k)
        assert how == want_how, trial
        if how:
            assert ep.tobytes() == want.tobytes(), trial
        seen[how] += 1
        seen["reversed"] += int(how == 2 and len(expected) == 2 and stroke.against_order(samples[:n], expected))
        seen["near, not partial"] += int(near_start and how != 1)
    assert min(seen.values()) > 5, seen


def test_canvas_stroke_origins_is_the_two_halves_in_one_call():
    rng = np.random.default_rng(14)
    for trial in range(60):
        old = _old_curve(rng)
        cf, ci = kernels.pack_curve(*old)
        k, t = len(old[2]), 3
        p = _placement(rng, t, trial % 2 == 1, AXES[trial % len(AXES)])
        pf, pi = kernels.pack_canvas(np.array(p[0]), *p[1:])
        n = int(rng.integers(2, 20))
        samples = rng.uniform(0, 1, (n, 2))
        cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(samples, axis=0), axis=1))])
        eq1 = trial % 3 != 0
        drive = np.array([0, k // 2, k - 1], dtype=np.int64)
        ep, inplane, origins = np.empty((k, 2)), np.empty((t, 3)), np.empty((t, 3), dtype=np.float32)
        got = kernels.canvas_stroke_origins(cf, ci, False, 0.0, 0.01, samples, n, cum, np.zeros(0), eq1, ep, drive,
                                            pf, pi, inplane, origins)
        if not eq1:
            assert got == (0, 1.0, False)
            continue
        ep2, inplane2, origins2 = np.empty((k, 2)), np.empty((t, 3)), np.empty((t, 3), dtype=np.float32)
        assert kernels.stroke_points_2d(cf, ci, False, 0.0, 0.01, samples, n, cum, np.zeros(0), True, ep2) == 2
        factor, exact = kernels.canvas_origins(ep2, drive, pf, pi, inplane2, origins2)
        assert got == (2, factor, exact)
        assert (ep.tobytes(), inplane.tobytes(), origins.tobytes()) == (ep2.tobytes(), inplane2.tobytes(),
                                                                        origins2.tobytes())


def test_the_canvas_layout_is_named_once():
    """``pack_canvas`` writes each field where its ``CANVAS_*`` offset says, and the fixed
    fields end where the variable ones start."""
    af, col_r, col_b = np.array([1.0, 2.0, 3.0, 4.0]), np.array([0, 1, 0]), np.array([0.0, 1.0, -1.0])
    view, front = np.array([1.0, 0.0, 0.0]), np.array([-2.0, 0.0, 0.0])
    pf, pi = kernels.pack_canvas(af, col_r, col_b, view, front, -2.0, np.array([0.1, 0.2]), True,
                                 np.ones((2, 3)), np.array([0.5, 0.6]), np.array([0.7]), 0.25)
    assert pf[kernels.CANVAS_AF:kernels.CANVAS_AF + 4].tolist() == af.tolist()
    assert pf[kernels.CANVAS_COL_B:kernels.CANVAS_COL_B + 3].tolist() == col_b.tolist()
    assert pf[kernels.CANVAS_VIEW:kernels.CANVAS_VIEW + 3].tolist() == view.tolist()
    assert pf[kernels.CANVAS_FRONT:kernels.CANVAS_FRONT + 3].tolist() == front.tolist()
    assert (pf[kernels.CANVAS_NEAR], pf[kernels.CANVAS_REACH]) == (-2.0, 0.25)
    assert pf[kernels.CANVAS_VARIABLE:].tolist() == [0.1, 0.2] + [1.0] * 6 + [0.5, 0.6, 0.7]
    assert pi[[kernels.CANVAS_LIMITED, kernels.CANVAS_T, kernels.CANVAS_R, kernels.CANVAS_J,
               kernels.CANVAS_A]].tolist() == [1, 2, 2, 2, 1]
    assert pi[kernels.CANVAS_COL_R:kernels.CANVAS_COL_R + 3].tolist() == col_r.tolist()
    assert len(pi) == kernels.CANVAS_INTS
    assert pf[kernels.CANVAS_DEPTH_REACH:kernels.CANVAS_DEPTH_REACH + 2].tolist() == [math.inf, math.inf]
    assert kernels.CANVAS_VARIABLE == kernels.CANVAS_DEPTH_REACH + 2 and kernels.CANVAS_INTS == kernels.CANVAS_COL_R + 3
