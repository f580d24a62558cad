"""The VMC bridge (``sketchx bridge vmc``) against receivers the project did not write: liblo's
``oscdump`` (Debian ``liblo-tools``) and python-osc's UDP server. A session replayed through a
real server arrives as one VMC frame per pose: every joint's local transform in Unity's axes,
then ``/VMC/Ext/T`` and ``/VMC/Ext/OK``; every datagram under 1,200 bytes."""
from __future__ import annotations

import json
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from pythonosc.dispatcher import Dispatcher
from pythonosc.osc_bundle import OscBundle
from pythonosc.osc_server import BlockingOSCUDPServer

from core.transforms import JointFrames
from service.bridges.vmc import MAX_DATAGRAM, BridgeError, VmcEncoder, from_unity, parse_target, to_unity
from service.client import LocalServer, endpoints_of
from tests.conftest import require_tools

from .server_helpers import finish, offline_replay, push, start, stroke_events, wait_file, write_jsonl


def test_unity_axes_mirror_x():
    """glTF right-handed -> Unity left-handed: (x, y, z) -> (-x, y, z), q -> (x, -y, -z, w); the
    mirrored rotation applied to the mirrored vector is the mirror of the rotated vector."""
    from scipy.spatial.transform import Rotation
    r = Rotation.from_euler("xyz", [20, -35, 50], degrees=True)
    v = np.array([[0.3, -0.2, 0.7]])
    t, q = to_unity(v, r.as_quat()[None])
    mirror = np.diag([-1.0, 1.0, 1.0])
    assert np.allclose(t, v @ mirror)
    assert np.allclose(Rotation.from_quat(q[0]).apply(t[0]), mirror @ r.apply(v[0]), atol=1e-6)
    back_t, back_q = from_unity(t, q)
    assert np.allclose(back_t, v) and np.allclose(back_q, r.as_quat()[None], atol=1e-7)


def test_bundles_stay_under_1200_bytes(default_character):
    names = list(default_character.rig.joint_names)
    enc = VmcEncoder(names, rename={names[3]: "x" * 200})
    frames = JointFrames.of_rig(default_character.rig)
    t, q = frames.local(default_character.rig.rest_positions)
    grams = enc.bundles(t, q, 12.5)
    assert len(grams) > 1 and all(len(g) <= MAX_DATAGRAM for g in grams)
    contents = [m for g in grams for m in OscBundle(g)]
    addresses = [m.address for m in contents]
    assert addresses[0] == "/VMC/Ext/Root/Pos" and addresses[-2:] == ["/VMC/Ext/T", "/VMC/Ext/OK"]
    bones = [m.params for m in contents if m.address == "/VMC/Ext/Bone/Pos"]
    assert [b[0] for b in bones] == [("x" * 200 if i == 3 else n) for i, n in enumerate(names)]
    assert contents[-2].params == [12.5] and contents[-1].params == [1]
    with pytest.raises(BridgeError, match="no joint named 'nope'"):
        VmcEncoder(names, rename={"nope": "Jaw"})
    with pytest.raises(BridgeError, match="HOST:PORT"):
        parse_target("localhost")


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_bound(port: int, proc, timeout: float = 10.0) -> None:
    """Until someone (``proc``) has bound UDP ``port``."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        assert proc.poll() is None, "oscdump exited"
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            try:
                s.bind(("0.0.0.0", port))
            except OSError:
                return
        time.sleep(0.05)
    raise AssertionError(f"oscdump did not bind UDP port {port}")


class Frames:
    """VMC frames as a python-osc server receives them: bones until ``/VMC/Ext/OK``."""

    def __init__(self):
        self.frames, self.times, self.bones, self.roots = [], [], {}, 0
        self.blends, self.blend = [], {}
        d = Dispatcher()
        d.map("/VMC/Ext/Blend/Val", lambda a, name, v: self.blend.__setitem__(name, v))
        d.map("/VMC/Ext/Blend/Apply", self._apply)
        d.map("/VMC/Ext/Bone/Pos", lambda a, name, *v: self.bones.__setitem__(name, v))
        d.map("/VMC/Ext/Root/Pos", lambda a, *v: setattr(self, "roots", self.roots + 1))
        d.map("/VMC/Ext/T", lambda a, t: self.times.append(t))
        d.map("/VMC/Ext/OK", self._ok)
        self.server = BlockingOSCUDPServer(("127.0.0.1", 0), d)
        self.server.socket.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.port = self.server.server_address[1]
        self.thread = threading.Thread(target=self.server.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True)
        self.thread.start()

    def _apply(self, address, *args):
        assert args == ()
        self.blends.append(self.blend)
        self.blend = {}

    def _ok(self, address, loaded):
        assert loaded == 1
        self.frames.append(self.bones)
        self.bones = {}

    def close(self):
        self.server.shutdown()
        self.server.server_close()


def _parse_oscdump(text):
    """oscdump lines -> frames [{name: (px, py, pz, qx, qy, qz, qw)}], T values and blend
    frames [{name: weight}] (``Blend/Val`` until ``Blend/Apply``)."""
    frames, times, bones = [], [], {}
    blends, blend = [], {}
    for line in text.splitlines():
        parts = line.split()
        if len(parts) < 2:                       # (Blend/Apply has no arguments, no type tag)
            continue
        address, args = parts[1], parts[3:]
        if address == "/VMC/Ext/Bone/Pos":
            bones[args[0].strip('"')] = tuple(float(x) for x in args[1:])
        elif address == "/VMC/Ext/T":
            times.append(float(args[0]))
        elif address == "/VMC/Ext/OK":
            frames.append(bones)
            bones = {}
        elif address == "/VMC/Ext/Blend/Val":
            blend[args[0].strip('"')] = float(args[1])
        elif address == "/VMC/Ext/Blend/Apply":
            blends.append(blend)
            blend = {}
    return frames, times, blends


def _expected_local(character, positions, rotations=None):
    frames = JointFrames.of_rig(character.rig)
    t, q = frames.local(positions, rotations)
    return to_unity(t, q)


def test_vmc_bridge_reaches_oscdump_and_python_osc(default_character, tmp_path):
    oscdump, = require_tools("oscdump", why="the VMC bridge's outside receiver (Debian package liblo-tools)")
    events = stroke_events(default_character, strokes_per_canvas=1, samples=8)
    session = write_jsonl(tmp_path / "strokes.jsonl", events)
    expected = offline_replay(default_character, events, rotations=True)
    names = default_character.rig.joint_names
    receiver = Frames()
    dump_port = _free_udp_port()
    dump = start([oscdump, "-L", dump_port])
    try:
        _wait_bound(dump_port, dump)
        with LocalServer("--character", "default", "--publish-every-event") as server:
            ready = tmp_path / "server.ready"
            ready.write_text(json.dumps(server.ready) + "\n")
            assert endpoints_of(str(ready)).poses == server.endpoints.poses
            bridges = []
            for k, port in enumerate((receiver.port, dump_port)):
                bridges.append(start([sys.executable, "-m", "sketchx", "bridge", "vmc", "--server", ready,
                                      "--target", f"127.0.0.1:{port}", "--count", len(expected),
                                      "--ready-file", tmp_path / f"bridge{k}.ready"]))
            for k, b in enumerate(bridges):
                wait_file(tmp_path / f"bridge{k}.ready", b)
            # 100 events/s: oscdump keeps the kernel default socket buffer (~200 kB, ~80 datagrams)
            assert push(server.endpoints, session, rate=100) == len(events)
            results = [finish(b) for b in bridges]
        for rc, lines, err in results:
            assert rc == 0, err
            assert lines[-1]["frames"] == len(expected) + 1 and lines[-1]["gaps"] == 0
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            dump.out_file.seek(0)
            dump_text = dump.out_file.read()
            if (len(receiver.frames) > len(expected) and dump_text.count("/VMC/Ext/OK") > len(expected)
                    and len(receiver.blends) >= len(expected)
                    and dump_text.count("/VMC/Ext/Blend/Apply") >= len(expected)):
                break
            time.sleep(0.05)
    finally:
        receiver.close()
        dump.terminate()
        dump.wait(timeout=10)
    dump_frames, dump_times, dump_blends = _parse_oscdump(dump_text)

    rest = default_character.rig.rest_positions
    want = [rest] + [p for _, p, _ in expected]                # the snapshot's pose, then each frame
    turns = [None] + [q for _, _, q in expected]               # the hinged jaw turns
    for label, got, tol in (("python-osc", receiver.frames, 1e-7), ("oscdump", dump_frames, 1e-6)):
        assert len(got) == len(want), label
        for frame, positions, turn in zip(got, want, turns):
            t, q = _expected_local(default_character, np.asarray(positions, dtype=np.float32), turn)
            assert list(frame) == list(names), label
            values = np.array([frame[n] for n in names], dtype=np.float64)
            assert np.abs(values[:, :3] - t).max() <= tol, label
            assert np.abs(values[:, 3:] - q).max() <= tol, label
    assert receiver.roots == len(want)
    assert receiver.times[0] == 0.0 and np.all(np.diff(receiver.times) >= 0) and receiver.times[-1] > 0
    assert np.allclose(dump_times, receiver.times, atol=1e-6)
    # T is source time: the events' own t, from the first pose's (not the server's receive clock)
    from core.events import event_from_dict
    from recordings.replay import replay
    pose_t = []
    replay(((d["t"], event_from_dict(d)) for d in events), default_character,
           on_pose=lambda seq, pose: pose_t.append(pose.t))
    want_t = (np.array(pose_t) - pose_t[0]).astype(np.float32)
    assert np.abs(np.array(receiver.times[1:]) - want_t).max() <= 1e-6
    # ARKit's 52 curves after each pose, the same at both receivers as core.blendshapes gives
    from core.blendshapes import ARKIT_NAMES, BlendRig
    blend = BlendRig(default_character)
    # (the server computes them from float64 positions, these from the float32 wire; oscdump
    # prints 6 decimals)
    for label, got, tol in (("python-osc", receiver.blends, 1e-6), ("oscdump", dump_blends, 2e-6)):
        assert len(got) == len(expected), label
        for frame, (_, positions, _) in zip(got, expected):
            assert list(frame) == list(ARKIT_NAMES), label
            want_c = blend.curves(np.asarray(positions, dtype=np.float32).astype(np.float64))
            assert np.abs(np.array([frame[n] for n in ARKIT_NAMES]) - want_c).max() <= tol, label
    assert max(max(f.values()) for f in receiver.blends) > 0.05      # the strokes moved curves
    (tmp_path / "oscdump.txt").write_text(dump_text)


def test_vmc_and_the_godot_rig_are_in_metres_for_a_character_in_other_units(tmp_path, lee_perry_smith_path):
    """VMC lengths are metres: a character whose unit is 2.5 cm (an OBJ) reaches a VMC
    receiver, and the Godot rig file, scaled by its ``units`` -- the wire itself stays in
    character units (``docs/protocol.md``)."""
    import trimesh

    from characters import load_character
    from characters.mesh_import import read_mesh
    from service.bridges.godot_rig import godot_rig
    from service.bridges.vmc import VmcBridge
    from sketchx.cli import main
    v, f = read_mesh(lee_perry_smith_path)
    obj = tmp_path / "lps.obj"
    trimesh.Trimesh(v, f, process=False).export(obj)
    assert main(["character", "init", str(obj), "--out", str(tmp_path), "--name", "lps",
                 "--metres-per-unit", "0.025"]) == 0
    character = load_character(tmp_path / "lps.character.json")
    names = character.rig.joint_names
    receiver = Frames()
    try:
        with LocalServer("--character", tmp_path / "lps.character.json") as server:
            client = server.client()
            bridge = VmcBridge(client, "lps", ("127.0.0.1", receiver.port))   # sends the rest pose
            deadline = time.monotonic() + 20
            while not receiver.frames and time.monotonic() < deadline:
                time.sleep(0.05)
            bridge.sub.close()
            client.close()
    finally:
        receiver.close()
    assert receiver.frames, "no VMC frame arrived"
    t, q = _expected_local(character, np.asarray(character.rig.rest_positions, dtype=np.float32))
    got = np.array([receiver.frames[0][n] for n in names], dtype=np.float64)
    assert np.abs(got[:, :3] - t * 0.025).max() <= 1e-7                # metres, not units
    assert np.abs(got[:, 3:] - q).max() <= 1e-7
    assert np.abs(t).max() > 1.0                                         # (units really differ)
    rig = godot_rig(character)
    rest = JointFrames.of_rig(character.rig).rest_local[0]
    for j in rig["joints"]:
        k = names.index(j["name"])
        assert np.allclose(j["rest_translation"], rest[k] * 0.025)
