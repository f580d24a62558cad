"""core.transforms: quaternions and parent-relative joint transforms."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from core.quaternion import canonical, from_matrix as quat_from_matrix, multiply as quat_multiply
from core.quaternion import rotate as quat_rotate, to_matrix as quat_to_matrix
from core.transforms import JointFrames, TransformError, rest_rotations


def random_rig(n=9, seed=0, scaled=True):
    """A chain-and-branch rig with rotated (and, optionally, scaled) rest transforms."""
    rng = np.random.default_rng(seed)
    parents = np.array([-1] + [int(rng.integers(0, j)) for j in range(1, n)])
    rest = np.tile(np.eye(4), (n, 1, 1))
    rest[:, :3, :3] = Rotation.random(n, random_state=seed).as_matrix()
    if scaled:
        rest[:, :3, :3] *= rng.uniform(0.5, 2.0, (n, 1, 1))
    rest[:, :3, 3] = rng.normal(size=(n, 3))
    return parents, rest


def test_quaternions_agree_with_scipy():
    r = Rotation.random(500, random_state=1)
    ref = canonical(r.as_quat())
    assert np.abs(quat_from_matrix(r.as_matrix()) - ref).max() < 1e-12
    assert np.abs(quat_to_matrix(ref) - r.as_matrix()).max() < 1e-12
    a, b = Rotation.random(50, random_state=2), Rotation.random(50, random_state=3)
    assert np.abs(canonical(quat_multiply(a.as_quat(), b.as_quat())) - canonical((a * b).as_quat())).max() < 1e-12
    v = np.random.default_rng(4).normal(size=(50, 3))
    assert np.abs(quat_rotate(a.as_quat(), v) - a.apply(v)).max() < 1e-12
    assert np.all(quat_from_matrix(r.as_matrix())[:, 3] >= 0)


def test_rest_rotations_are_the_nearest_rotation():
    _, rest = random_rig()
    rot = rest_rotations(rest)
    assert np.allclose(np.einsum("jik,jil->jkl", rot, rot), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(rot), 1.0)
    s = np.linalg.norm(rest[:, :3, 0], axis=-1)      # uniform scale: the rotation is the matrix / scale
    assert np.abs(rot - rest[:, :3, :3] / s[:, None, None]).max() < 1e-12


@pytest.mark.parametrize("with_rotations", [False, True])
def test_local_transforms_compose_back_to_world(with_rotations):
    parents, rest = random_rig()
    frames = JointFrames(parents, rest)
    rng = np.random.default_rng(5)
    x = rest[:, :3, 3] + rng.normal(scale=0.1, size=(len(parents), 3))
    q = Rotation.random(len(parents), random_state=6).as_quat() if with_rotations else None
    t, lq = frames.local(x, q)
    world = frames.world(x, q)
    for j, p in enumerate(parents):
        local = np.eye(4)
        local[:3, :3] = quat_to_matrix(lq[j])
        local[:3, 3] = t[j]
        composed = local if p < 0 else world[p] @ local
        assert np.abs(composed - world[j]).max() < 1e-12
    assert np.all(lq[:, 3] >= 0)
    expected = Rotation.from_quat(q).as_matrix() @ rest_rotations(rest) if with_rotations else rest_rotations(rest)
    assert np.abs(world[:, :3, :3] - expected).max() < 1e-12


def test_rest_pose_gives_the_rest_local_transforms():
    parents, rest = random_rig(scaled=False)
    frames = JointFrames(parents, rest)
    t, q = frames.local(rest[:, :3, 3])
    identity = np.tile([0.0, 0.0, 0.0, 1.0], (len(parents), 1))
    t2, q2 = frames.local(rest[:, :3, 3], identity)
    assert np.abs(t - t2).max() < 1e-12 and np.abs(q - q2).max() < 1e-12
    for j, p in enumerate(parents):
        local = rest[j] if p < 0 else np.linalg.inv(rest[p]) @ rest[j]
        assert np.abs(t[j] - local[:3, 3]).max() < 1e-12
        assert np.abs(quat_to_matrix(q[j]) - local[:3, :3]).max() < 1e-12


def test_bad_input_names_the_array():
    parents, rest = random_rig()
    frames = JointFrames(parents, rest)
    with pytest.raises(TransformError, match=r"positions: expected \(9, 3\)"):
        frames.local(np.zeros((8, 3)))
    with pytest.raises(TransformError, match=r"rotations\[2\]: zero quaternion"):
        q = np.tile([0.0, 0.0, 0.0, 1.0], (9, 1))
        q[2] = 0
        frames.local(rest[:, :3, 3], q)
    bad = rest.copy()
    bad[3, :3, :3] = 0
    with pytest.raises(TransformError, match=r"rest_world\[3\]: rest transform has a zero scale"):
        JointFrames(parents, bad)


def test_the_worked_example_of_docs_protocol():
    """The numbers of docs/protocol.md §Local transforms, worked example."""
    from core.quaternion import from_axis_angle
    rest = np.tile(np.eye(4), (3, 1, 1))
    rest[1, :3, 3], rest[2, :3, 3] = (0, -0.03, 0.02), (0, -0.08, 0.06)
    rest[1, :3, :3] = Rotation.from_euler("x", 30, degrees=True).as_matrix()
    frames = JointFrames([-1, 0, 1], rest)
    t, q = frames.rest_local
    assert np.allclose(t[2], (0, -0.023301, 0.059641), atol=1e-6)
    assert np.allclose(q[1], (0.258819, 0, 0, 0.965926), atol=1e-6)
    assert np.allclose(q[2], (-0.258819, 0, 0, 0.965926), atol=1e-6)
    x = np.array([[0, 0, 0], [0, -0.032, 0.021], [0.001, -0.085, 0.062]])
    t, q = frames.local(x)
    assert np.allclose(t[2], (0.001, -0.025399, 0.062007), atol=1e-6)
    assert np.allclose(q[2], (-0.258819, 0, 0, 0.965926), atol=1e-6)
    turn = np.tile([0.0, 0.0, 0.0, 1.0], (3, 1))
    turn[1] = turn[2] = from_axis_angle([1, 0, 0], np.radians(10))
    assert np.allclose(turn[1], (0.087156, 0, 0, 0.996195), atol=1e-6)
    t, q = frames.local(x, turn)
    assert np.allclose(q[1], (0.342020, 0, 0, 0.939693), atol=1e-6)
    assert np.allclose(frames.world_rotations(turn)[2], (0.087156, 0, 0, 0.996195), atol=1e-6)
    assert np.allclose(q[2], (-0.258819, 0, 0, 0.965926), atol=1e-6)
    assert np.allclose(t[2], (0.001, -0.014246, 0.065476), atol=1e-6)
