"""The default character's skin weights: biharmonic weights on the surface, cut at the mouth and eyes.

1. **Biharmonic weights** (libigl, :func:`characters.autoweights.auto_weights` with
   ``method="biharmonic"``): each region joint j holds weight 1 at its vertex, every vertex
   further along the surface than the feature's radius R_j from every joint is held by the root
   ``head``, and the weights in between minimise the surface's Laplacian energy -- smooth, with
   no crease where two joints' pulls meet (the benchmark in ``docs/method.md`` compares them
   with the earlier distance falloffs).
2. **Cuts** across the mouth and the eyes: the mesh has a lip seam (``mesh.cut_mouth``), whose
   upper rim pulls only with the upper lip and lower rim only with the lower lip and the jaw;
   around it (past the corners, and the skin either side) the lips' and the jaw's weights are
   multiplied by smooth (quintic) steps across the mouth line -- the upper lip pulls only
   above it, the lower lip and the jaw only below it, handing over within ``MOUTH_BAND`` of
   the line; the lids pull only on the upper half of the eye (below the brow) and the brows
   only above the lids.
3. Per vertex the ``MAX_REGION_INFLUENCES`` strongest region weights are kept, rounded down to
   multiples of 2**-20, and the root ``head`` takes the remainder ``1 - sum``, so every row
   sums to exactly 1.0 in floating point.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse

from ..autoweights import CUTOFF, auto_weights
from .mesh import FEATURES, lip_sides
from .rig import JOINT_NAMES

#: Region influences kept per vertex (the root makes one more: 4 in all, what glTF carries).
MAX_REGION_INFLUENCES = 3
#: Weights are multiples of this (exact binary fractions).
WEIGHT_QUANTUM = 2.0 ** -20

#: Half-height (metres) of the band across the mouth line where the lips' and the jaw's pulls
#: hand over beside the lip seam (measured, ``benchmarks/bench_deformation.py``: 2 mm and the
#: earlier 3.5 mm part the lips alike, 14.2 mm; 2 mm keeps the jaw-open pose's p99.9 lower).
MOUTH_BAND = 0.002
_MOUTH_Y = FEATURES["mouth_y"]
#: The brows pull only above the upper lid: their weights fade in between these heights (m)
#: above the eye's centre, just below the brows' joints (measured, ``benchmarks/bench_deformation.py``:
#: 4-26 mm with the brows' 32 mm radius lifts the brows 7.3 -> 8.1 mm, where 8-18 mm and 28 mm
#: did; 4-22 mm and 34 mm lift them as far but cost the lids' turn 0.1 mm).
BROW_GATE = (0.004, 0.026)
_EYE_Y = FEATURES["eye"][1]
_BROW_Y = FEATURES["brow_y"]

#: Falloff radius (metres) per joint-name prefix; first match wins.
#: Joints of one region overlap (radius ~1.5x their spacing) so that moving all of them together
#: moves the feature as a whole, not as separate lumps.
RADII = (
    ("brow_", 0.032),
    ("lid_", 0.015),
    ("nose_tip", 0.016),
    ("nose_", 0.012),
    ("cheek_", 0.026),
    ("lip_", 0.018),
    ("mouth_corner_", 0.016),
    ("jaw", 0.062),
)


#: What version 4 used (the brows 28 mm wide, fading in 8-18 mm above the eye): kept for
#: :func:`falloff_weights`, the benchmark's earlier weights.
EARLIER_RADII = tuple((p, 0.028 if p == "brow_" else r) for p, r in RADII)
EARLIER_BROW_GATE = (0.008, 0.018)


def _radius(name: str, radii=RADII) -> float:
    for prefix, r in radii:
        if name.startswith(prefix):
            return r
    raise ValueError(f"no falloff radius for joint {name!r}")


def _step(e0, e1, x):
    t = np.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * t * (t * (6.0 * t - 15.0) + 10.0)


def _gate(name: str, vertices: np.ndarray, mouth_band: float | None = None, brow_gate=BROW_GATE) -> np.ndarray:
    """(V,) in [0, 1]: where joint ``name`` may pull at all."""
    x, y = vertices[:, 0], vertices[:, 1]
    mouth_line = _MOUTH_Y + 0.0012 * (x / FEATURES["mouth_half_width"]) ** 2
    band = MOUTH_BAND if mouth_band is None else mouth_band
    above_mouth = _step(mouth_line - band, mouth_line + band, y)
    side = lip_sides(vertices)                 # the lip seam's rims: wholly upper or lower lip
    above_mouth = np.where(side > 0, 1.0, np.where(side < 0, 0.0, above_mouth))
    if name.startswith("lip_upper"):
        return above_mouth
    if name.startswith("lip_lower") or name == "jaw":
        return 1.0 - above_mouth
    if name.startswith("lid_"):       # the upper half of the eye, below the brow
        return _step(_EYE_Y - 0.004, _EYE_Y + 0.003, y) * _step(_BROW_Y - 0.004, _BROW_Y - 0.012, y)
    if name.startswith("brow_"):      # above the upper lid
        return _step(_EYE_Y + brow_gate[0], _EYE_Y + brow_gate[1], y)
    return np.ones(len(vertices))


def _checked(vertices, joint_positions):
    """(vertices, joint positions) as float64 arrays, the joints checked against ``JOINT_NAMES``."""
    v = np.asarray(vertices, dtype=np.float64)
    jp = np.asarray(joint_positions, dtype=np.float64)
    if jp.shape != (len(JOINT_NAMES), 3):
        raise ValueError(f"joint_positions: expected ({len(JOINT_NAMES)}, 3), got {jp.shape}")
    return v, jp


def _keep_strongest(f) -> None:
    """Zero all but the ``MAX_REGION_INFLUENCES`` strongest joints per vertex of (V, J) ``f``,
    in place (stable sort: ties break by joint order)."""
    order = np.argsort(-f, axis=1, kind="stable")
    np.put_along_axis(f, order[:, MAX_REGION_INFLUENCES:], 0.0, axis=1)


def skin_weights(vertices: np.ndarray, joint_positions: np.ndarray, faces: np.ndarray) -> scipy.sparse.csr_matrix:
    """Skin weights of the default head.

    Parameters
    ----------
    vertices : (V, 3) float, rest mesh
    joint_positions : (J, 3) float, rest joints in ``JOINT_NAMES`` order (root first)
    faces : (F, 3) int, the mesh's triangles

    Returns
    -------
    (V, J) csr_matrix, non-negative, every row sums to exactly 1, at most
    ``MAX_REGION_INFLUENCES + 1`` non-zeros per row
    """
    v, jp = _checked(vertices, joint_positions)
    region_joints = JOINT_NAMES[1:]          # the root is JOINT_NAMES[0]: column 0 below
    parents = np.array([-1] + [0] * len(region_joints))
    # Biharmonic weights on the surface, each joint's support reaching its feature's radius.
    radii = {name: _radius(name) / CUTOFF for name in region_joints}
    # (no handle patches: measured, they shorten this head's ranges -- brows 8.1 -> 7.5 mm,
    # smile 5.6 -> 4.7 mm -- and break its demo's p99.9)
    smooth = auto_weights(v, faces, jp, parents, names=JOINT_NAMES, radii=radii, min_weight=0.0,
                          method="biharmonic", max_influences=None, handle_scale=0.0).toarray()
    f = smooth[:, 1:] * np.column_stack([_gate(name, v) for name in region_joints])

    _keep_strongest(f)

    w_region = np.floor(f / WEIGHT_QUANTUM) * WEIGHT_QUANTUM
    w_root = 1.0 - w_region.sum(axis=1)

    dense = np.column_stack([w_root, w_region])
    rows, cols = np.nonzero(dense)
    return scipy.sparse.csr_matrix((dense[rows, cols], (rows, cols)), shape=dense.shape)


def falloff_weights(vertices: np.ndarray, joint_positions: np.ndarray,
                    mouth_band: float = 0.0012) -> scipy.sparse.csr_matrix:
    """The default head's first weights (generator version 1), kept for the deformation
    benchmark's side-by-side: a compact falloff ``(1 - (d/R_j)^2)^3`` of the straight-line
    distance per joint, the same cuts (then +-1.2 mm across the mouth line), the vertex
    following the joints by ``1 - prod(1 - f_j)``.

    Parameters
    ----------
    vertices : (V, 3) float, rest mesh
    joint_positions : (J, 3) float, rest joints in ``JOINT_NAMES`` order (root first)

    Returns
    -------
    (V, J) csr_matrix, non-negative, every row sums to exactly 1, at most
    ``MAX_REGION_INFLUENCES + 1`` non-zeros per row
    """
    v, jp = _checked(vertices, joint_positions)
    region_joints = JOINT_NAMES[1:]          # the root is JOINT_NAMES[0]: column 0 below
    f = np.zeros((len(v), len(region_joints)))
    for k, name in enumerate(region_joints):
        delta = v - jp[k + 1]
        d2 = delta[:, 0] ** 2 + delta[:, 1] ** 2 + delta[:, 2] ** 2
        s = np.clip(1.0 - d2 / _radius(name, EARLIER_RADII) ** 2, 0.0, None)
        f[:, k] = s * s * s * _gate(name, v, mouth_band, EARLIER_BROW_GATE)

    _keep_strongest(f)

    total = f.sum(axis=1)
    follow = 1.0 - np.prod(1.0 - np.clip(f, 0.0, 1.0), axis=1)
    share = np.where(total[:, None] > 0, f / np.where(total > 0, total, 1.0)[:, None], 0.0)
    w_region = np.floor(share * follow[:, None] / WEIGHT_QUANTUM) * WEIGHT_QUANTUM
    w_root = 1.0 - w_region.sum(axis=1)

    dense = np.column_stack([w_root, w_region])
    rows, cols = np.nonzero(dense)
    return scipy.sparse.csr_matrix((dense[rows, cols], (rows, cols)), shape=dense.shape)
