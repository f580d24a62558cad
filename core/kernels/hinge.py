"""A hinge's turns, compiled (``core.hinge``'s rule; the reference: ``core.reference.hinge``,
the same bits): a joint put on its arc, the joints it carries turned with it, the turn's
quaternion."""
from __future__ import annotations

import math

import numpy as np

from .jit import kernel


@kernel
def _hinge_angle(p, k, pivot, e1, e2):
    """The hinge angle of row k of ``p`` (``core.hinge.HingeModel.angle_of``)."""
    dx = p[k, 0] - pivot[0]
    dy = p[k, 1] - pivot[1]
    dz = p[k, 2] - pivot[2]
    return math.atan2(dx * e2[0] + dy * e2[1] + dz * e2[2], dx * e1[0] + dy * e1[1] + dz * e1[2])


@kernel
def _hinge_quaternion(axis, theta, q):
    """(x, y, z, w) of the turn by θ about the unit ``axis`` into ``q`` (4,)."""
    h = 0.5 * theta
    s = math.sin(h)
    q[0] = axis[0] * s
    q[1] = axis[1] * s
    q[2] = axis[2] * s
    q[3] = math.cos(h)


@kernel
def _hinge_matrix(axis, theta):
    """The turn by θ about the unit ``axis``, its (3, 3) matrix row by row as a 9-tuple: the
    matrix of ``core.quaternion.to_matrix`` of :func:`_hinge_quaternion` (in scalars: no
    array made per turn)."""
    h = 0.5 * theta
    s = math.sin(h)
    qx, qy, qz, qw = axis[0] * s, axis[1] * s, axis[2] * s, math.cos(h)
    n = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    x, y, z, w = qx / n, qy / n, qz / n, qw / n
    return (1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
            2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
            2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y))


@kernel
def _turn_row(m, pivot, src, k, out, j):
    """Row k of ``src`` turned by the matrix ``m`` (:func:`_hinge_matrix`'s 9-tuple) about
    the hinge's ``pivot`` into row j of ``out``."""
    dx = src[k, 0] - pivot[0]
    dy = src[k, 1] - pivot[1]
    dz = src[k, 2] - pivot[2]
    out[j, 0] = m[0] * dx + m[1] * dy + m[2] * dz + pivot[0]
    out[j, 1] = m[3] * dx + m[4] * dy + m[5] * dz + pivot[1]
    out[j, 2] = m[6] * dx + m[7] * dy + m[8] * dz + pivot[2]


@kernel
def hinge_place(p, k, pivot, axis, e1, e2, rest, lo, hi, out):
    """Row k of ``p`` put on the hinge joint's arc: its angle clamped
    to [lo, hi], the rest position ``rest`` (1, 3) turned by it, into row k of ``out``."""
    theta = _hinge_angle(p, k, pivot, e1, e2)
    if lo > theta:
        theta = lo
    if hi < theta:
        theta = hi
    _turn_row(_hinge_matrix(axis, theta), pivot, rest, 0, out, k)


@kernel
def hinge_turn(moved, pivot, axis, e1, e2, rest, carried_rest, carried_reach, limited, out, q):
    """The turn of the joints a hinge moves (``core.reference.hinge.hinge_turn``): ``moved`` (k, 3) the
    joint's position, then the carried joints'. Writes their turned positions to ``out``
    (k, 3) and the quaternion to ``q`` (4,); returns θ, or 0.0 (nothing written) when
    |θ| <= 1e-12. ``limited``: the carried joints' reach holds θ back (the rule is in
    ``core.reference.hinge.hinge_turn``'s docstring)."""
    theta = _hinge_angle(moved, 0, pivot, e1, e2)
    if abs(theta) <= 1e-12:
        return 0.0
    k = moved.shape[0]
    held = theta
    if limited and k > 1:
        ax, ay, az = axis[0], axis[1], axis[2]
        room = math.inf
        for i in range(1, k):
            dx = moved[i, 0] - pivot[0]
            dy = moved[i, 1] - pivot[1]
            dz = moved[i, 2] - pivot[2]
            ux, uy, uz = ay * dz - az * dy, az * dx - ax * dz, ax * dy - ay * dx
            arm = math.sqrt(ux * ux + uy * uy + uz * uz)
            if arm > 0:
                ox = moved[i, 0] - carried_rest[i - 1, 0]
                oy = moved[i, 1] - carried_rest[i - 1, 1]
                oz = moved[i, 2] - carried_rest[i - 1, 2]
                reach = carried_reach[i - 1]
                left = reach - math.sqrt(ox * ox + oy * oy + oz * oz)
                if 0.2 * reach > left:
                    left = 0.2 * reach
                if left / arm < room:
                    room = left / arm
        held = abs(theta)
        if room < held:
            held = room
        held = math.copysign(held, theta)
    m = _hinge_matrix(axis, held)
    if held != theta:                      # the joint goes back along its arc too
        theta = held
        _turn_row(m, pivot, rest, 0, out, 0)
    else:
        out[0, 0], out[0, 1], out[0, 2] = moved[0, 0], moved[0, 1], moved[0, 2]
    for i in range(1, k):
        _turn_row(m, pivot, moved, i, out, i)
    _hinge_quaternion(axis, theta, q)
    return theta


@kernel
def hinge_rotate(points, pivot, axis, theta, out):
    """``points`` (n, 3) turned by θ about the hinge line into ``out`` (n, 3)."""
    m = _hinge_matrix(axis, theta)
    for i in range(points.shape[0]):
        _turn_row(m, pivot, points, i, out, i)


# --------------------------------------------------------------------------- a region, a pose
# One call per region sample (:func:`hinged_rows`) and one per pose (:func:`pose_turns`), on
# packed tables (:func:`core.hinge.pack_region_hinges`, :class:`core.hinge.PoseTurns`): a
# numpy call or a kernel call costs about a microsecond, the arithmetic of a few joints much
# less.

#: Columns of a region's hinge table (one row a hinge): pivot, axis, e1, e2, rest, lo, hi.
RH_PIVOT, RH_AXIS, RH_E1, RH_E2, RH_REST, RH_LO, RH_HI, RH_COLUMNS = 0, 3, 6, 9, 12, 15, 16, 17


@kernel
def hinged_rows(p, rows, table):
    """Each hinge of a region (``table`` (h, RH_COLUMNS), its joint at row ``rows[i]`` of
    ``p`` (t, 3), writable) put on its arc in place (:func:`hinge_place`, in table order).
    Returns the smallest factor ``limit / θ`` of the joints' angles past their limits (the
    turn held back), or NaN when none is past them."""
    least = math.nan
    for i in range(rows.shape[0]):
        r = rows[i]
        pivot = table[i, RH_PIVOT:RH_PIVOT + 3]
        e1 = table[i, RH_E1:RH_E1 + 3]
        e2 = table[i, RH_E2:RH_E2 + 3]
        lo = table[i, RH_LO]
        hi = table[i, RH_HI]
        theta = _hinge_angle(p, r, pivot, e1, e2)
        held = 1.0
        if theta > hi:
            held = hi / theta
        elif theta < lo:
            held = lo / theta
        if held < 1.0 and not least < held:      # min(held, least) as Python's min; NaN: none yet
            least = held
        if lo > theta:
            theta = lo
        if hi < theta:
            theta = hi
        _turn_row(_hinge_matrix(table[i, RH_AXIS:RH_AXIS + 3], theta), pivot,
                  table[i:i + 1, RH_REST:RH_REST + 3], 0, p, r)
    return least


#: Columns of a pose's unit table (one row a unit): its rows ``moved[start:end]``, its kind
#: (UNIT_SET: hinges that each move only their own joint, a lid's; UNIT_CARRIER: one hinge
#: with the joints it carries and those following it), the rows the carrier's turn moves
#: (its joint and the carried ones; the rest follow), whether the carried joints' reach holds
#: its turn back; and its state: whether its kept turn is made, whether it turns.
PU_START, PU_END, PU_KIND, PU_TURNED, PU_LIMITED, PU_MADE, PU_TURNS, PU_COLUMNS = 0, 1, 2, 3, 4, 5, 6, 7
UNIT_SET, UNIT_CARRIER = 0, 1
#: Columns of a pose's row table (one row a moved joint): its hinge's pivot, axis, e1, e2 (a
#: set: the joint's own hinge; a carrier: its hinge on every row), the carried joint's rest
#: and reach (a carrier's carried rows), the hinge joint's rest and the followers' share (a
#: carrier's first row).
PR_PIVOT, PR_AXIS, PR_E1, PR_E2, PR_CREST, PR_CREACH, PR_REST, PR_FOLLOW, PR_COLUMNS = 0, 3, 6, 9, 12, 15, 16, 19, 20
#: Then the row's state: the position its unit's turn was made from, its turned position,
#: its quaternion.
PS_KEY, PS_ROW, PS_QUAT, PR_ALL = 20, 23, 26, 30


@kernel
def _same_rows(p, moved, s, e, table):
    """Rows ``moved[s:e]`` of ``p`` are bit for bit the keys of ``table`` (``cached_turn``)."""
    for i in range(s, e):
        j = moved[i]
        for c in range(3):
            a = p[j, c]
            b = table[i, PS_KEY + c]
            if a != b or math.copysign(1.0, a) != math.copysign(1.0, b):
                return False
    return True


@kernel
def _turn_set(table, s, e):
    """A set's turn of its keys (``core.reference.hinge.set_turn``): each joint's angle, its
    quaternion (the identity under 1e-12); True when one is turned."""
    any_turn = False
    keys = table[:, PS_KEY:PS_KEY + 3]
    for i in range(s, e):
        theta = _hinge_angle(keys, i, table[i, PR_PIVOT:PR_PIVOT + 3], table[i, PR_E1:PR_E1 + 3],
                             table[i, PR_E2:PR_E2 + 3])
        if abs(theta) <= 1e-12:
            table[i, PS_QUAT], table[i, PS_QUAT + 1], table[i, PS_QUAT + 2], table[i, PS_QUAT + 3] = 0.0, 0.0, 0.0, 1.0
        else:
            any_turn = True
            _hinge_quaternion(table[i, PR_AXIS:PR_AXIS + 3], theta, table[i, PS_QUAT:PS_QUAT + 4])
        for c in range(3):
            table[i, PS_ROW + c] = table[i, PS_KEY + c]
    return any_turn


@kernel
def _turn_carrier(table, s, e, n, limited):
    """A carrier's turn of its keys (``core.reference.hinge.carrier_turn``): :func:`hinge_turn` of
    its first ``n`` rows, the followers turned by their share of θ; True when it turns."""
    pivot = table[s, PR_PIVOT:PR_PIVOT + 3]
    axis = table[s, PR_AXIS:PR_AXIS + 3]
    q = table[s, PS_QUAT:PS_QUAT + 4]
    theta = hinge_turn(table[s:s + n, PS_KEY:PS_KEY + 3], pivot, axis, table[s, PR_E1:PR_E1 + 3],
                       table[s, PR_E2:PR_E2 + 3], table[s:s + 1, PR_REST:PR_REST + 3],
                       table[s + 1:s + n, PR_CREST:PR_CREST + 3], table[s + 1:s + n, PR_CREACH], limited,
                       table[s:s + n, PS_ROW:PS_ROW + 3], q)
    if theta == 0.0:
        return False
    for i in range(s + 1, s + n):
        for c in range(4):
            table[i, PS_QUAT + c] = q[c]
    if e > s + n:
        share = table[s, PR_FOLLOW] * theta
        m = _hinge_matrix(axis, share)
        _hinge_quaternion(axis, share, table[s + n, PS_QUAT:PS_QUAT + 4])
        for i in range(s + n, e):
            _turn_row(m, pivot, table[:, PS_KEY:PS_KEY + 3], i, table[:, PS_ROW:PS_ROW + 3], i)
            for c in range(4):
                table[i, PS_QUAT + c] = table[s + n, PS_QUAT + c]
    return True


@kernel
def pose_turns(p, units, moved, table, rot):
    """Every hinge unit's turn applied to a pose's positions ``p`` (J, 3), in unit order (a
    unit sees the rows the units before it turned): a unit whose rows ``moved[start:end]`` are
    bit for bit the ones its kept turn was made from (``table``'s keys) keeps it; the others
    are turned again (their keys, turned rows and quaternions into ``table``, whether made and
    whether it turns into ``units``) and their joints' rotations written into ``rot`` (J, 4):
    the quaternions, or the identity when the unit does not turn. A turned unit's rows are
    written over ``p``. Returns -1 when no unit was turned again, else how many units turn
    now."""
    changed = False
    for u in range(units.shape[0]):
        s, e = units[u, PU_START], units[u, PU_END]
        if not (units[u, PU_MADE] and _same_rows(p, moved, s, e, table)):
            changed = True
            for i in range(s, e):
                for c in range(3):
                    table[i, PS_KEY + c] = p[moved[i], c]
            if units[u, PU_KIND] == UNIT_SET:
                turned = _turn_set(table, s, e)
            else:
                turned = _turn_carrier(table, s, e, units[u, PU_TURNED], units[u, PU_LIMITED] != 0)
            units[u, PU_MADE] = 1
            units[u, PU_TURNS] = 1 if turned else 0
            for i in range(s, e):
                for c in range(4):
                    rot[moved[i], c] = table[i, PS_QUAT + c] if turned else (1.0 if c == 3 else 0.0)
        if units[u, PU_TURNS]:
            for i in range(s, e):
                for c in range(3):
                    p[moved[i], c] = table[i, PS_ROW + c]
    if not changed:
        return -1
    count = 0
    for u in range(units.shape[0]):
        count += units[u, PU_TURNS]
    return count
