"""Animation: keys, interpolation on edit points, sampling (core/animation.py)."""
import numpy as np
import pytest

from core.animation import Animation, Key
from core.poses import PoseError
from tests.core.test_poses import close, region as _region, state


def pose(points, d=(0.01, 0.01, 0.0), **kw):
    """One region's pose (the pose tests' builder with this file's default d)."""
    return _region(points, d=d, **kw)


def brow(y, d=0.01):
    return pose([(0.1, y), (0.5, y + 0.1), (0.9, y)], d=(d, d, 0.0))


KEYS = [(0.0, state(brow_l=brow(0.2))), (1.0, state(brow_l=brow(0.8, 0.05))), (3.0, state(brow_l=brow(0.4)))]


def y_at(anim, t):
    return anim.state_at(t)["regions"]["brow_l"]["edit_points"][0][1]


def test_keys_are_sorted_and_validated():
    anim = Animation(tuple(reversed(KEYS)))
    assert [k.time for k in anim.keys] == [0.0, 1.0, 3.0]
    assert isinstance(anim.keys[0], Key)
    assert anim.duration == 3.0 and anim.regions == ("brow_l",)


def test_linear_interpolation_matches_keys_and_midpoints():
    anim = Animation(KEYS)
    for t, s in KEYS:
        got, want = anim.state_at(t)["regions"]["brow_l"], s["regions"]["brow_l"]
        assert close(got["edit_points"], want["edit_points"]) and close(got["d"], want["d"])
        assert got == want
    assert y_at(anim, 0.5) == pytest.approx(0.5)
    assert y_at(anim, 2.0) == pytest.approx(0.6)
    assert anim.state_at(0.25)["regions"]["brow_l"]["d"][0] == pytest.approx(0.02)


def test_holds_before_and_after():
    anim = Animation([(1.0, KEYS[0][1]), (2.0, KEYS[1][1])])
    assert y_at(anim, 0.0) == pytest.approx(0.2)
    assert y_at(anim, 9.0) == pytest.approx(0.8)


def test_smooth_passes_through_keys_is_c1_and_never_overshoots():
    keys = [(0.0, state(brow_l=brow(0.0))), (1.0, state(brow_l=brow(0.9))), (2.0, state(brow_l=brow(0.9, 0.0))),
            (3.0, state(brow_l=brow(0.1)))]
    anim = Animation(keys, interpolation="smooth")
    for t, s in keys:
        assert close(anim.state_at(t)["regions"]["brow_l"]["edit_points"], s["regions"]["brow_l"]["edit_points"])
    ts = np.linspace(0, 3, 601)
    ys = np.array([y_at(anim, t) for t in ts])
    assert ys.min() >= 0.0 - 1e-12 and ys.max() <= 0.9 + 1e-12      # bounded by the keys
    assert np.all(np.abs(ys[ts.searchsorted(1.0):ts.searchsorted(2.0)] - 0.9) < 1e-12)  # flat stays flat
    d = np.array([anim.state_at(t)["regions"]["brow_l"]["d"][0] for t in ts])
    assert d.min() >= 0.0
    slope = np.diff(ys) / np.diff(ts)
    assert np.max(np.abs(np.diff(slope))) < 0.2                     # no kink (C1)
    lin = Animation(keys)
    assert y_at(anim, 0.5) != pytest.approx(y_at(lin, 0.5))         # really not linear


def test_regions_missing_from_some_keys_interpolate_between_their_own_keys():
    jaw = lambda y: pose([(0.5, y)] * 3)
    keys = [(0.0, state(brow_l=brow(0.2), jaw=jaw(0.0))), (1.0, state(brow_l=brow(0.4))),
            (2.0, state(brow_l=brow(0.6), jaw=jaw(1.0)))]
    anim = Animation(keys)
    s = anim.state_at(1.0)
    assert set(s["regions"]) == {"brow_l", "jaw"}
    assert s["regions"]["jaw"]["edit_points"][0][1] == pytest.approx(0.5)


def test_billboard_offset_and_normal_interpolate():
    a = pose([(0.5, 0.5, 0.5)] * 3, surface="billboard", offset=(0.0, 0.0, 0.0), normal=(0, 0, 1))
    b = pose([(0.5, 0.5, 0.5)] * 3, surface="billboard", offset=(0.2, 0.0, 0.4), normal=(1, 0, 0))
    mid = Animation([(0.0, state(nose=a)), (1.0, state(nose=b))]).state_at(0.5)["regions"]["nose"]
    assert close(mid["offset"], [0.1, 0.0, 0.2])
    assert close(mid["normal"], [2 ** -0.5, 0.0, 2 ** -0.5])          # renormalised


def test_a_change_of_surface_or_canvas_holds_the_earlier_key():
    a = pose([(0.2, 0.5)] * 3, canvas="nose")
    b = pose([(0.5, 0.5, 0.5)] * 3, surface="billboard", offset=(0.2, 0.0, 0.4))
    c = pose([(0.8, 0.5)] * 3, canvas="nose_front")
    anim = Animation([(0.0, state(nose=a)), (1.0, state(nose=b)), (2.0, state(nose=c))])
    assert anim.state_at(0.5)["regions"]["nose"] == a
    assert anim.state_at(1.0)["regions"]["nose"] == b
    assert anim.state_at(1.5)["regions"]["nose"] == b
    assert anim.state_at(2.5)["regions"]["nose"] == c


def test_rest_keys_jump_without_a_rest_provider():
    rest = {"surface": None, "d": [0.01, 0.01, 0.0]}
    anim = Animation([(0.0, state(brow_l=rest)), (1.0, state(brow_l=brow(0.8)))])
    assert anim.state_at(0.5)["regions"]["brow_l"] == rest
    assert anim.state_at(1.0)["regions"]["brow_l"] == brow(0.8)


def test_rest_keys_interpolate_through_the_rest_provider():
    calls = []

    def rest(region, like):
        calls.append((region, like["surface"], like.get("canvas")))
        return {**like, "edit_points": [[0.5, 0.0]] * len(like["edit_points"])}

    at_rest = {"surface": None, "d": [0.01, 0.01, 0.0]}
    keys = [(0.0, state(brow_l=at_rest)), (1.0, state(brow_l=brow(0.8))), (2.0, state(brow_l=at_rest))]
    anim = Animation(keys).with_rest(rest)
    assert anim.state_at(0.0)["regions"]["brow_l"] == at_rest          # on a rest key: exactly rest
    mid = anim.state_at(0.5)["regions"]["brow_l"]
    assert mid["surface"] == "canvas" and close(mid["edit_points"], [[0.3, 0.4], [0.5, 0.45], [0.7, 0.4]])
    assert close(anim.state_at(1.5)["regions"]["brow_l"]["edit_points"], mid["edit_points"])
    assert calls == [("brow_l", "canvas", "c")] * 2
    assert Animation(keys).state_at(0.5)["regions"]["brow_l"] == at_rest


def test_frame_times_any_rate():
    anim = Animation(KEYS, fps=24)
    t = anim.frame_times()
    assert len(t) == 73 and t[0] == 0.0 and t[-1] == 3.0
    assert np.allclose(np.diff(t), 1 / 24)
    assert len(anim.frame_times(7)) == 22          # 3 s at 7 fps: 0, 1/7, ..., 21/7 = 3
    t = anim.frame_times(2.5)                      # 0, 0.4, ..., 2.8, then the last key
    assert len(t) == 9 and t[-1] == 3.0 and t[-2] == pytest.approx(2.8)
    assert np.all(np.diff(t) > 0)
    frames = anim.sample(10)
    assert len(frames) == 31 and frames[5][1]["regions"]["brow_l"]["edit_points"][0][1] == pytest.approx(0.5)


def test_single_key():
    anim = Animation([(0.5, KEYS[0][1])])
    assert anim.frame_times(30).tolist() == [0.5]
    assert y_at(anim, 0.0) == pytest.approx(0.2)


def test_from_session_keys():
    anim = Animation.from_session_keys({1.0: KEYS[1][1], 0.0: KEYS[0][1]}, fps=12, interpolation="smooth")
    assert [k.time for k in anim.keys] == [0.0, 1.0] and anim.fps == 12.0


@pytest.mark.parametrize("kwargs, field", [
    (dict(keys=()), "keys"),
    (dict(keys=[(-1.0, KEYS[0][1])]), "keys[0].time"),
    (dict(keys=[(float("nan"), KEYS[0][1])]), "keys[0].time"),
    (dict(keys=[(0.0, KEYS[0][1]), (0.0, KEYS[1][1])]), "keys[1].time"),
    (dict(keys=[(0.0, state(brow_l=pose([(0, float("nan"))] * 3)))]), "keys[0].pose.regions.brow_l.edit_points[0][1]"),
    (dict(keys=KEYS, fps=0), "fps"),
    (dict(keys=KEYS, interpolation="cubic"), "interpolation"),
])
def test_bad_animations_name_the_field(kwargs, field):
    with pytest.raises(PoseError) as e:
        Animation(**kwargs)
    assert e.value.field == field


def test_session_rest_reproduces_rest_on_the_default_head():
    """The rest provider's entries, applied, put each region back at rest (its joints lie on the
    surface, so the canvas ray cast finds them again), for 1-, 2- and 3-joint regions."""
    from core.animation import session_rest
    from core.posing import PosingSession
    from characters import load_character
    c = load_character("default")
    s = PosingSession(c)
    rest = session_rest(s)
    for region in c.setup.regions:
        canvas = next(cv.name for cv in c.setup.canvases if cv.region == region.name)
        like = {"surface": "canvas", "canvas": canvas, "d": list(region.displacement), "scale": s.scale,
                "edit_points": [[0.1, 0.9], [0.5, 0.1], [0.9, 0.9]] + [[0.95, 0.5]] * (len(region.joints) - 3)}
        entry = rest(region.name, like)
        assert entry["surface"] == "canvas" and len(entry["edit_points"]) == len(like["edit_points"])
        s.reset()
        got = s.load_state({"version": 1, "regions": {region.name: entry}}).positions
        idx = c.region_joint_indices(region.name)
        np.testing.assert_allclose(got[idx], c.rig.rest_positions[idx], rtol=0, atol=1e-6 * c.scale)
