"""The hinge kernels (``core.kernels``: ``hinge_place``, ``hinge_turn``, ``hinge_rotate`` and
what they share, the angle, the quaternion, the matrix) held to their readable reference
(``core.reference.hinge``) bit for bit, branch by branch: angles inside and outside the
limits, turns under the 1e-12 threshold, carried joints limited and not, with and without an
arm, and the joint sent back along its arc; and the per-sample calls built on them
(``hinged_rows``: a region's hinges placed; ``pose_turns``: a pose's hinge units turned, kept
or made again) held to ``reference.hinged_rows`` / ``reference.pose_turns``."""
from __future__ import annotations

import math

import numpy as np

from core import kernels
from core.reference import hinge as ref


def _hinge(rng):
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    pivot = rng.normal(0, 0.1, 3)
    rest = pivot + rng.normal(0, 0.1, 3)
    u0 = rest - pivot
    u0 = u0 - axis * float(u0 @ axis)
    e1 = u0 / np.linalg.norm(u0)
    e2 = np.cross(axis, e1)
    return pivot, axis, e1, e2, rest.reshape(1, 3)


def test_hinge_place_is_the_reference_bit_for_bit():
    rng = np.random.default_rng(51)
    seen = {"inside": 0, "below": 0, "above": 0}
    for trial in range(2000):
        pivot, axis, e1, e2, rest = _hinge(rng)
        lo, hi = sorted(rng.uniform(-1.5, 1.5, 2))
        p = rng.normal(0, 0.1, (3, 3)) + pivot
        row = int(rng.integers(0, 3))
        got = p.copy()
        kernels.hinge_place(got, row, pivot, axis, e1, e2, rest, lo, hi, got)
        want = p.copy()
        want[row] = ref.hinge_place(p[row], pivot, axis, e1, e2, rest, lo, hi)
        assert got.tobytes() == want.tobytes(), trial
        theta = ref.hinge_angle(p[row], pivot, e1, e2)
        seen["below" if theta < lo else "above" if theta > hi else "inside"] += 1
    assert min(seen.values()) > 100, seen


def test_hinge_rotate_is_the_reference_bit_for_bit():
    rng = np.random.default_rng(52)
    for trial in range(500):
        pivot, axis, _, _, _ = _hinge(rng)
        pts = rng.normal(0, 0.1, (int(rng.integers(1, 9)), 3))
        theta = float(rng.uniform(-math.pi, math.pi))
        out = np.empty_like(pts)
        kernels.hinge_rotate(pts, pivot, axis, theta, out)
        assert out.tobytes() == ref.hinge_rotate(pts, pivot, axis, theta).tobytes(), trial


def test_hinge_turn_is_the_reference_bit_for_bit():
    rng = np.random.default_rng(53)
    seen = {"no turn": 0, "free": 0, "held back": 0, "not held": 0, "on the axis": 0, "alone": 0}
    for trial in range(3000):
        pivot, axis, e1, e2, rest = _hinge(rng)
        k = int(rng.integers(1, 5))
        theta = float(rng.uniform(-0.6, 0.6)) if trial % 10 else float(rng.uniform(-1e-12, 1e-12))
        joint = ref.hinge_rotate(rest, pivot, axis, theta)[0] + rng.normal(0, 1e-4, 3) * (trial % 10 != 0)
        if trial % 10 == 0:
            joint = rest[0].copy()                                   # at rest: |θ| under 1e-12
        carried = pivot + rng.normal(0, 0.05, (k - 1, 3))
        if trial % 13 == 0 and k > 1:
            carried[0] = pivot + axis * 0.03                         # on the axis: no arm
        moved = np.vstack([joint, carried])
        carried_rest = carried + rng.normal(0, 0.01, (k - 1, 3))
        carried_reach = rng.uniform(0.002, 0.05, k - 1)
        limited = trial % 3 != 0
        out, q = np.full((k, 3), 7.0), np.full(4, 7.0)
        got = kernels.hinge_turn(moved, pivot, axis, e1, e2, rest, carried_rest, carried_reach, limited, out, q)
        want = ref.hinge_turn(moved, pivot, axis, e1, e2, rest, carried_rest, carried_reach, limited)
        if want is None:
            assert got == 0.0 and (out == 7.0).all() and (q == 7.0).all(), trial
            seen["no turn"] += 1
            continue
        held, rows, quat = want
        assert got == held, trial
        assert out.tobytes() == rows.tobytes() and q.tobytes() == quat.tobytes(), trial
        angle = ref.hinge_angle(joint, pivot, e1, e2)
        seen["held back" if held != angle else "not held" if limited and k > 1 else "free"] += 1
        seen["on the axis"] += int(trial % 13 == 0 and k > 1)
        seen["alone"] += int(k == 1)
    assert min(seen.values()) > 20, seen


def test_the_hinge_matrix_is_core_quaternions():
    """The matrix the kernels turn by is ``core.quaternion.to_matrix`` of the turn's
    quaternion, bit for bit (``hinge_rotate`` of the unit vectors gives its columns)."""
    rng = np.random.default_rng(54)
    for _ in range(500):
        _, axis, _, _, _ = _hinge(rng)
        theta = float(rng.uniform(-math.pi, math.pi))
        cols = np.empty((3, 3))
        kernels.hinge_rotate(np.eye(3), np.zeros(3), axis, theta, cols)
        assert cols.T.tobytes() == ref.hinge_matrix(axis, theta).tobytes()


def _table(hinges):
    from core.kernels import hinge as kh
    table = np.empty((len(hinges), kh.RH_COLUMNS))
    for t, (pivot, axis, e1, e2, rest, lo, hi) in zip(table, hinges):
        t[kh.RH_PIVOT:kh.RH_PIVOT + 3], t[kh.RH_AXIS:kh.RH_AXIS + 3] = pivot, axis
        t[kh.RH_E1:kh.RH_E1 + 3], t[kh.RH_E2:kh.RH_E2 + 3], t[kh.RH_REST:kh.RH_REST + 3] = e1, e2, rest[0]
        t[kh.RH_LO], t[kh.RH_HI] = lo, hi
    return table


def test_hinged_rows_is_the_reference_bit_for_bit():
    """A region's hinges placed in one call (``kernels.hinged_rows``): every joint on its arc
    and the smallest factor of the turns held back, as ``reference.hinged_rows``."""
    rng = np.random.default_rng(55)
    seen = {"none held": 0, "one held": 0, "several held": 0, "below": 0, "above": 0}
    for trial in range(1500):
        t = int(rng.integers(1, 6))
        h = int(rng.integers(1, t + 1))
        rows = rng.permutation(t)[:h].astype(np.int64)
        hinges = []
        for _ in range(h):
            lo, hi = sorted(rng.uniform(-1.2, 1.2, 2))
            hinges.append(_hinge(rng) + (lo, hi))
        p = rng.normal(0, 0.1, (t, 3))
        got = p.copy()
        least = kernels.hinged_rows(got, rows, _table(hinges))
        want, want_least = ref.hinged_rows(p, rows, *zip(*[x[:5] for x in hinges]), [x[5:] for x in hinges])
        assert got.tobytes() == want.tobytes(), trial
        if want_least is None:
            assert math.isnan(least), trial
        else:
            assert least == want_least and math.copysign(1, least) == math.copysign(1, want_least), trial
        angles = [ref.hinge_angle(p[r], x[0], x[2], x[3]) for r, x in zip(rows, hinges)]
        held = [a for a, x in zip(angles, hinges) if a < x[5] or a > x[6]]
        seen[["none held", "one held"][len(held)] if len(held) < 2 else "several held"] += 1
        seen["below"] += sum(a < x[5] for a, x in zip(angles, hinges))
        seen["above"] += sum(a > x[6] for a, x in zip(angles, hinges))
    assert min(seen.values()) > 50, seen


def _units(rng, joints):
    """Random hinge units on distinct joints of a rig of ``joints``: bare lone hinges, sets of
    them, carriers with and without carried and following joints."""
    from core.hinge import HingeModel, HingeSet
    free = list(rng.permutation(joints))
    units = []
    while len(free) >= 4 and len(units) < 4:
        kind = int(rng.integers(0, 3))
        if kind < 2:
            models = []
            for _ in range(1 if kind == 0 else int(rng.integers(2, 4))):
                pivot, axis, _, _, rest = _hinge(rng)
                models.append(HingeModel(free.pop(), rest[0], pivot, axis, (-1.0, 1.0), []))
            units.append(models[0] if kind == 0 else HingeSet(models))
        else:
            pivot, axis, _, _, rest = _hinge(rng)
            c, f = int(rng.integers(0, 3)), int(rng.integers(0, 3))
            c = max(c, int(f == 0))                    # something carried or following
            carried = [free.pop() for _ in range(min(c, len(free) - 1))]
            follows = [free.pop() for _ in range(min(f, len(free)))]
            reach = rng.uniform(0.002, 0.05, len(carried))
            if rng.random() < 0.3:
                reach[:] = np.inf
            units.append(HingeModel(free.pop() if free else carried.pop(), rest[0], pivot, axis, (-1.0, 1.0),
                                    carried, math.inf, pivot + rng.normal(0, 0.05, (len(carried), 3)), reach,
                                    follows, float(rng.uniform(0.1, 0.9))))
    return units


def _reference_unit(u, limited):
    from core.hinge import HingeSet
    if isinstance(u, HingeSet) or u._alone:
        ms = u.models if isinstance(u, HingeSet) else [u]
        return u.moved, lambda m: ref.set_turn(m, [h.pivot for h in ms], [h.axis for h in ms],
                                               [h.e1 for h in ms], [h.e2 for h in ms])
    return u.moved, lambda m: ref.carrier_turn(m, u._k_turned, u.pivot, u.axis, u.e1, u.e2, u.rest.reshape(1, 3),
                                               u.carried_rest, u.carried_reach, limited and u._limited, u.follow)


def test_pose_turns_is_the_reference_bit_for_bit():
    """A pose's hinge units turned in one call (``kernels.pose_turns`` on a
    ``core.hinge.PoseTurns``), pose after pose, as ``reference.pose_turns``: kept turns
    (the same rows, bit for bit), turns made again, units that do not turn, a signed zero."""
    from core.hinge import HingeSet, PoseTurns
    rng = np.random.default_rng(56)
    seen = {"kept": 0, "made": 0, "no turn": 0, "set": 0, "carrier": 0, "follows": 0, "signed zero": 0}
    for trial in range(150):
        joints = int(rng.integers(6, 16))
        units = _units(rng, joints)
        limited = bool(trial % 3)
        packed = PoseTurns(units, joints, limited)
        refs = [_reference_unit(u, limited) for u in units]
        kept, rot = [None] * len(units), np.tile([0.0, 0.0, 0.0, 1.0], (joints, 1))
        p = rng.normal(0, 0.1, (joints, 3))
        for step in range(12):
            for u in units:
                r = rng.random()
                if r < 0.3:                             # this unit's joints move
                    p[u.moved] += rng.normal(0, 0.03, (len(u.moved), 3))
                elif r < 0.4:                           # back to rest: no turn
                    ms = u.models if isinstance(u, HingeSet) else [u]
                    for m in ms:
                        p[m.joint] = m.rest
            if step in (4, 5):                          # 0.0, then -0.0: equal, but not the same bits
                p[units[0].moved[0], 0] = 0.0 if step == 4 else -0.0
                seen["signed zero"] += step == 5
            got_p = p.copy()
            code = kernels.pose_turns(got_p, *packed.args())
            want_p, kept, rot, changed = ref.pose_turns(p, refs, kept, rot)
            assert got_p.tobytes() == want_p.tobytes(), (trial, step)
            assert (code >= 0) == changed, (trial, step)
            assert packed.rot.tobytes() == rot.tobytes(), (trial, step)
            if changed:
                assert code == sum(k[1] is not None for k in kept), (trial, step)
            seen["made" if changed else "kept"] += 1
            seen["no turn"] += sum(k[1] is None for k in kept)
            for u in units:
                kind = "set" if isinstance(u, HingeSet) or u._alone else "carrier"
                seen[kind] += 1
                seen["follows"] += int(kind == "carrier" and len(u.follows) > 0)
    assert min(seen.values()) > 10, seen


def test_a_hinge_regions_sample_in_one_call_is_the_two_calls(default_character):
    """The per-sample paths of a hinge region's canvas and mesh strokes place the hinges in
    the placement's kernel call (``kernels.canvas_joints_hinged``,
    ``kernels.mesh_edit_joints_hinged``, ``kernels.refine_hits_hinged`` for joints cast back
    onto R_m): the same joints and held factor, bit for bit, as the
    placement without them followed by ``kernels.hinged_rows`` -- strokes across each hinge
    region's canvases to their edges, and across each hinge region on the mesh."""
    from core.posing import PosingSession
    session = PosingSession(default_character)
    rng = np.random.default_rng(57)
    seen = {"canvas": 0, "mesh": 0, "mesh, cast back": 0, "held": 0}
    for name, hinges in session._region_tables.items():
        m = session.regions[name]
        for canvas in default_character.setup.canvases:
            placement = session._canvas_map(m, canvas.name)[3]
            if placement._cols is None:
                continue
            for sweep in range(4):
                n = 20
                s = np.linspace(0.0, 1.0, n)[:, None]
                a, b = rng.uniform(0.0, 1.0, 2), rng.uniform(0.0, 1.0, 2)
                samples = np.clip(a + (b - a) * s + np.array([0.0, 0.4]) * np.sin(np.pi * s) * (-1) ** sweep, 0, 1)
                cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(samples, axis=0), axis=1))])
                for k in range(2, n + 1):
                    args = (kernels.NO_CURVE, False, 0.0, 0.0, samples, k, cum, np.zeros(0), True, m.drive, m.count)
                    ep, joints, factor, held = placement.joints_of_sample(*args, hinges)
                    want_ep, want, want_factor = placement.joints_of_sample(*args)
                    if held is None:
                        continue                                   # (the numpy path: placed after)
                    want_held = kernels.hinged_rows(want, *hinges)
                    assert (ep.tobytes(), joints.tobytes(), factor) == (want_ep.tobytes(), want.tobytes(), want_factor)
                    assert held == want_held or (math.isnan(held) and math.isnan(want_held))
                    seen["canvas"] += 1
                    seen["held"] += not math.isnan(held)
        placement = session._mesh_placement(m)
        rest = m.rest
        for sweep in range(4):
            n = 16
            a = rest[0] + rng.normal(0, 0.01, 3)
            b = rest[-1] + rng.normal(0, 0.01, 3) + [0.0, 0.02 * (sweep - 1.5), 0.0]
            pts = a + (b - a) * np.linspace(0, 1, n)[:, None]
            origins, dirs = pts + [0.0, 0.0, 1.0], np.tile([0.0, 0.0, -1.0], (n, 1))
            hits, _ = session.caster.cast(origins, dirs)
            rays = np.hstack([origins, dirs])                       # (origin, direction) a row
            for k in range(2, n + 1):
                got = placement.joints_of_stroke(rays, hits, k, m.count, False, hinges)
                ep, joints, factor = placement.joints_of_stroke(rays, hits, k, m.count, False)
                seen["mesh, cast back"] += factor != 1.0
                want_held = kernels.hinged_rows(joints, *hinges)
                assert (got[0].tobytes(), got[1].tobytes(), got[2]) == (ep.tobytes(), joints.tobytes(), factor)
                assert got[3] == want_held or (math.isnan(got[3]) and math.isnan(want_held))
                seen["mesh"] += 1
    assert seen["canvas"] > 100 and seen["mesh"] - seen["mesh, cast back"] > 20 and seen["mesh, cast back"] > 20 \
        and seen["held"] > 0, seen
