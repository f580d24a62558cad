"""Local transforms on the wire (``trs/<character>`` topics, layout ``p3q4t3q4``) equal the glTF
export's joint node transforms for the same pose, read back from the exported file with
pygltflib: on the default head, the Lee Perry-Smith head (CC-BY 3.0, shared/assets/
lee-perry-smith/LICENSE.txt) and a small rig with rotated and scaled rest transforms; and they
reach Python and Node.js subscribers of a real server."""
from __future__ import annotations

import json

import numpy as np
import pygltflib
import pytest

from characters.default_head.demo_pose import EXPRESSION, stroke_for
from characters.gltf_import import GltfDocument
from characters.gltf_build import pose_positions
from characters.gltf_export import export_positions
from core.events import StrokeSample
from core.posing import PosingSession
from core.quaternion import canonical
from core.transforms import JointFrames
from service import protocol as P
from service.client import LocalServer
from tests.characters.test_gltf_export import small_character

from .server_helpers import SUBSCRIBER, finish, offline_replay, push, start, start_python, stroke_events, wait_file, write_jsonl
from .test_server_replay import NODE_DIR, _node_modules


def posed_state(character):
    """Pose ``character`` with the demo strokes its setup has canvases for: (positions, state)."""
    session = PosingSession(character)
    canvases = {c.name for c in character.setup.canvases}
    t = 0.0
    for k, (region, targets) in enumerate(EXPRESSION.items(), start=1):
        if region in session.regions and region in canvases:
            for sample in stroke_for(session, region, targets, k, t):
                session.apply(sample)
            t += 1.0
    pose = session.pose()
    return pose, session.state()


def small_posed():
    """The 7-joint test rig (rest rotations, a 1.5 scale on the chin) with its regions stroked."""
    c = small_character("small-trs")
    session = PosingSession(c)
    t = 0.0
    for k, region in enumerate(("brow_r", "brow_l", "jaw"), start=1):
        canvas = next(cv for cv in c.setup.canvases if cv.region == region)
        for i in range(12):
            u = i / 11
            phase = "down" if i == 0 else "up" if i == 11 else "move"
            session.apply(StrokeSample(t=t, stroke=k, phase=phase, surface="canvas", character=c.name,
                                       canvas=canvas.name, x=0.1 + 0.8 * u, y=0.5 + 0.3 * np.sin(np.pi * u)))
            t += 0.01
    return c, session.pose(), session.state()


def node_trs(path, count):
    """(translations (J, 3), rotations (J, 4) canonical) of the ``count`` joint nodes of a file (the
    skin's joints: a character from a glTF file keeps the file's own nodes before them)."""
    gltf = pygltflib.GLTF2().load(str(path))
    nodes = [gltf.nodes[i] for i in gltf.skins[0].joints]
    assert len(nodes) == count
    t = np.array([n.translation or [0.0, 0.0, 0.0] for n in nodes], dtype=np.float64)
    q = canonical(np.array([n.rotation or [0.0, 0.0, 0.0, 1.0] for n in nodes], dtype=np.float64))
    assert all(n.scale is None for n in nodes)                       # scale 1, as on the wire
    return gltf, t, q


def wire_frame(character, pose):
    """The pose as a subscriber of ``trs/`` decodes it (the server's own encoder)."""
    frames = JointFrames.of_rig(character.rig)
    frame = P.PoseFrame(character.name, 3, 1, pose.t, 0.0, pose.changed, "0" * 16, None,
                        P.joint_trs(frames, pose.positions, pose.rotations))
    return P.decode_update(frame.encode())


@pytest.fixture(scope="module", params=["default", "lee-perry-smith", "small-rotated-rig"])
def posed(request):
    if request.param == "default":
        from characters import load_character
        c = load_character("default")
        pose, state = posed_state(c)
    elif request.param == "lee-perry-smith":
        from characters.autorig import lee_perry_smith_character
        c = lee_perry_smith_character(request.getfixturevalue("lee_perry_smith_path"))
        pose, state = posed_state(c)
    else:
        c, pose, state = small_posed()
    return c, pose, state


def test_local_transforms_equal_the_gltf_joint_nodes(posed, tmp_path):
    character, pose, state = posed
    moved = np.linalg.norm(pose.positions - character.rig.rest_positions, axis=1)
    assert moved.max() > 1e-3 * np.ptp(character.vertices, axis=0).max()   # a real pose, not rest
    path = _export_pose(tmp_path / "pose.glb", character, state)
    _, t, q = node_trs(path, len(character.rig))
    frame = wire_frame(character, pose)
    scale = max(1.0, float(np.abs(t).max()))
    assert np.abs(frame.local_translations - t).max() < 2e-7 * scale
    assert np.abs(canonical(frame.local_rotations) - q).max() < 1e-6
    np.testing.assert_array_equal(frame.positions, np.asarray(pose.positions, dtype="<f4"))


def test_world_rotations_compose_the_exported_rest(posed, tmp_path):
    """The frame's world rotations are the file's joint world rotations (rest, for translation-only
    poses): composing the nodes' rotations down the hierarchy gives them."""
    character, pose, state = posed
    path = _export_pose(tmp_path / "pose.glb", character, state)
    _, _, q = node_trs(path, len(character.rig))
    from core.quaternion import multiply
    world = q.copy()
    parents = character.rig.parents
    for j in range(len(parents)):                # parents come before children in these rigs
        chain, p = [j], parents[j]
        while p >= 0:
            chain.append(p)
            p = parents[p]
        w = np.array([0.0, 0.0, 0.0, 1.0])
        for k in reversed(chain):
            w = multiply(w, q[k])
        world[j] = w
    frame = wire_frame(character, pose)
    assert np.abs(canonical(frame.rotations) - canonical(world)).max() < 1e-6


def test_trs_topic_round_trip_and_bad_layouts():
    c, pose, _ = small_posed()
    frames = JointFrames.of_rig(c.rig)
    trs = P.joint_trs(frames, pose.positions)
    frame = P.PoseFrame(c.name, 9, 2, 1.5, 7.0, ("jaw",), "0123456789abcdef", None, trs)
    topic, header, data = frame.encode()
    assert topic == b"trs/" + c.name.encode() and len(data) == 56 * len(c.rig)
    h = P.unpack(header)
    assert h["layout"] == "p3q4t3q4" and h["joints"] == len(c.rig)
    back = P.decode_update([topic, header, data])
    np.testing.assert_array_equal(back.trs, trs)
    assert back.seq == 9 and back.changed == ("jaw",)
    with pytest.raises(P.ProtocolError, match="layout"):
        P.decode_update([b"pose/" + c.name.encode(), header, data])          # trs data on a pose/ topic
    with pytest.raises(P.ProtocolError, match="56 bytes per joint"):
        P.decode_update([topic, header, data[:-4]])
    plain = P.PoseFrame(c.name, 9, 2, 1.5, 7.0, ("jaw",), "0123456789abcdef", pose.positions).encode()
    with pytest.raises(P.ProtocolError, match="layout"):
        P.decode_update([topic, plain[1], plain[2]])
    # snapshots carry the same layout and the rest transforms relative to the parents
    desc = P.RigDescription.of_character(c, frames)
    snap = P.Snapshot(c.name, 9, 2, desc, 1.5, pose.positions, 7.0, trs)
    back = P.Snapshot.from_map(P.unpack(P.pack(snap.to_map())))
    np.testing.assert_array_equal(back.trs, trs)
    rest_t, rest_q = frames.rest_local
    np.testing.assert_array_equal(back.rig.rest_local, np.concatenate([rest_t, rest_q], 1).astype("<f4"))
    assert back.as_frame(local=True).local_rotations.shape == (len(c.rig), 4)


def test_subscribers_of_a_real_server_get_the_exported_transforms(default_character, tmp_path):
    """A replayed session reaches a Python ``local=True`` subscriber and the Node.js subscriber
    (``--local``); every frame's local transforms equal the exported animation's joint
    translations (per frame) and node rotations; a ``pose/`` subscriber alongside still gets p3."""
    _node_modules()
    events = stroke_events(default_character, strokes_per_canvas=1, samples=10)
    path = write_jsonl(tmp_path / "strokes.jsonl", events)
    expected = offline_replay(default_character, events)
    with LocalServer("--character", "default", "--publish-every-event") as server:
        eps = json.dumps(server.endpoints.to_map())
        py = start_python(SUBSCRIBER, eps, "default", len(expected), tmp_path / "py.ready", "local")
        node = start(["node", NODE_DIR / "subscriber.mjs", "--poses", server.endpoints.poses[0],
                      "--commands", server.endpoints.commands[0], "--count", len(expected),
                      "--timeout-ms", 20000, "--ready-file", tmp_path / "node.ready", "--local"])
        plain = server.client().subscribe("default")
        wait_file(tmp_path / "py.ready", py)
        wait_file(tmp_path / "node.ready", node)
        assert push(server.endpoints, path) == len(events)
        rc_py, py_lines, py_err = finish(py)
        rc_node, node_lines, node_err = finish(node)
        plain_frames = list(plain.poses(timeout=2.0))
        assert rc_py == 0, py_err
        assert rc_node == 0, node_err
    positions = np.stack([p for _, p in expected]).astype(np.float64)
    assert len(plain_frames) == len(expected) and all(f.trs is None for f in plain_frames)
    times = np.arange(len(expected)) * 0.01
    glb = export_positions(tmp_path / "stream.glb", default_character, times, positions)
    gltf, _, node_q = node_trs(glb, len(default_character.rig))
    doc = GltfDocument(glb, gltf)
    anim = gltf.animations[0]
    moves = [ch for ch in anim.channels if ch.target.path == "translation"]
    file_t = np.stack([doc.accessor(anim.samplers[ch.sampler].output)
                       for ch in sorted(moves, key=lambda ch: ch.target.node)], axis=1)   # (F, J, 3)
    file_q = np.repeat(node_q[None], len(expected), axis=0)          # (F, J, 4): the nodes' own
    for ch in anim.channels:                                          # ... or the hinged jaw's track
        if ch.target.path == "rotation":
            file_q[:, ch.target.node] = canonical(doc.accessor(anim.samplers[ch.sampler].output))
    py_trs = np.array([line["trs"] for line in py_lines])
    node_frames = node_lines[1:]
    assert py_trs.shape == (len(expected), len(default_character.rig), 14) and len(node_frames) == len(expected)
    for f, (_, pos) in enumerate(expected):
        np.testing.assert_array_equal(py_trs[f, :, :3], pos)
        assert np.abs(py_trs[f, :, 7:10] - file_t[f]).max() < 1e-7
        # the file's rotations are read back from the float32 positions (the angle of a hinge
        # joint on its arc): on a lid's ~12 mm arm that angle is good to ~4e-7 only
        assert np.abs(canonical(py_trs[f, :, 10:14]) - file_q[f]).max() < 1e-6
        nf = node_frames[f]
        np.testing.assert_array_equal(np.array(nf["positions"], dtype="<f4"), pos)
        np.testing.assert_array_equal(np.array(nf["local_translations"], dtype="<f4"), py_trs[f, :, 7:10])
        np.testing.assert_array_equal(np.array(nf["local_rotations"], dtype="<f4"), py_trs[f, :, 10:14])
    assert node_frames[-1]["gaps"] == 0


def test_turning_joints_travel_in_the_frames():
    """A pose with rotations (a hinge: ``Pose.rotations``) reaches subscribers as world rotations
    ``Q R_rest`` and local transforms that compose back to them."""
    from core.quaternion import from_axis_angle, multiply, rotate
    c, pose, _ = small_posed()
    frames = JointFrames.of_rig(c.rig)
    q = np.tile([0.0, 0.0, 0.0, 1.0], (len(c.rig), 1))
    jaw, chin = c.rig.index("jaw"), c.rig.index("chin")
    q[jaw] = q[chin] = from_axis_angle([1, 0, 0], np.radians(12))
    turned = type(pose)(pose.character, pose.t, pose.positions, pose.changed, q)
    frame = wire_frame(c, turned)
    assert np.abs(canonical(frame.rotations[jaw]) - canonical(multiply(q[jaw], frames.rest_quat[jaw]))).max() < 1e-6
    parents = c.rig.parents
    for j in range(len(parents)):
        p = parents[j]
        if p < 0:
            continue
        world_q = multiply(frame.rotations[p], frame.local_rotations[j])
        world_x = frame.positions[p] + rotate(frame.rotations[p], frame.local_translations[j])
        assert np.abs(canonical(world_q) - canonical(frame.rotations[j])).max() < 1e-6
        assert np.abs(world_x - frame.positions[j]).max() < 1e-6
    plain = wire_frame(c, pose)
    assert np.abs(canonical(frame.local_rotations[chin]) - canonical(plain.local_rotations[chin])).max() < 1e-6
    assert np.abs(frame.local_translations[chin] - plain.local_translations[chin]).max() > 1e-4


def _export_pose(path, character, state):
    """One pose as ``sketchx export POSE`` writes it: the joint nodes hold it, a one-frame
    animation too."""
    positions = pose_positions(character, [state])
    return export_positions(path, character, [0.0], positions, node_positions=positions[0],
                            animation_name="sketchx-pose")
