"""Similar heads pose alike: the Lee Perry-Smith head (CC-BY 3.0) and a copy of it scaled and
moved, each rigged by ``auto_face_rig``, give the same pose relative to the head's size (within
1 %), the reach limits and the hinged jaw's measured turn included -- every length the rig,
its weights' slopes and its d derive from scales with the head."""
import numpy as np
import pytest

from characters.autorig import auto_face_rig
from characters.expressions import EXPRESSIONS, expression_range, pose_expression
from core.posing import PosingSession

SCALE, SHIFT = 0.37, np.array([12.0, -3.5, 40.0])


@pytest.fixture(scope="module")
def pair(lee_perry_smith_path):
    from characters.mesh_import import read_mesh
    v, f = read_mesh(lee_perry_smith_path)
    return auto_face_rig(v, f, "lps"), auto_face_rig(v * SCALE + SHIFT, f, "lps-small")


def test_the_rig_scales_with_the_head(pair):
    a, b = pair
    size = a.scale
    assert np.abs((b.rig.rest_positions - SHIFT) / SCALE - a.rig.rest_positions).max() <= 0.01 * size
    for ra, rb in zip(a.setup.regions, b.setup.regions):
        assert np.allclose(rb.displacement, ra.displacement * SCALE, rtol=0.01), ra.name


@pytest.mark.parametrize("name", list(EXPRESSIONS))
def test_every_expression_poses_alike_relative_to_head_size(pair, name):
    a, b = pair
    sa, sb = PosingSession(a), PosingSession(b)
    pa, pb = pose_expression(sa, EXPRESSIONS[name]), pose_expression(sb, EXPRESSIONS[name])
    da = pa.positions - a.rig.rest_positions
    db = (pb.positions - b.rig.rest_positions) / SCALE
    moved = np.abs(da).max()
    assert moved > 0.005 * a.scale, name
    assert np.abs(da - db).max() <= 0.01 * moved, name
    assert sa.limited.keys() == sb.limited.keys(), name
    for k in sa.limited:
        assert sb.limited[k] == pytest.approx(sa.limited[k], rel=0.01), (name, k)
    ra, rb = expression_range(a, pa), expression_range(b, pb)      # mm at an adult's size
    for k in ra:
        assert rb[k] == pytest.approx(ra[k], rel=0.01, abs=0.05), (name, k)
