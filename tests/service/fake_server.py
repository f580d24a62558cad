"""A posing server's ZeroMQ side played by the tests: real ROUTER and PUB sockets in this
process that answer snapshots truthfully and publish whatever a broken server would (bad
units, NaN bones, oversized frames), or go quiet. For clients, bridges and the gateway."""
from __future__ import annotations

import threading

import msgpack
import zmq

from core.transforms import JointFrames
from service.protocol import Endpoints, Heartbeat, PoseFrame, Reply, RigDescription, Snapshot, joint_trs


class FakeServer:
    """A ROUTER answering ``snapshot`` / ``status`` for the default character, a PUB to publish
    anything on. ``serve`` False: requests are read and never answered (a server gone)."""

    def __init__(self, character, commands="tcp://127.0.0.1:*", poses="tcp://127.0.0.1:*"):
        self.ctx = zmq.Context.instance()
        self.character = character
        self.frames = JointFrames.of_rig(character.rig)
        self.rig = RigDescription.of_character(character, self.frames)
        self.router = self.ctx.socket(zmq.ROUTER)
        self.router.linger = 0
        self.router.bind(commands)
        self.pub = self.ctx.socket(zmq.PUB)
        self.pub.linger = 0
        self.pub.bind(poses)
        self.endpoints = Endpoints(["tcp://127.0.0.1:1"], [self.router.last_endpoint.decode()],
                                   [self.pub.last_endpoint.decode()])
        self.seq, self.epoch, self.serve = 0, 7, True
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._main, daemon=True)
        self._thread.start()

    def trs(self):
        rest = self.character.rig.rest_positions
        return joint_trs(self.frames, rest)

    def snapshot(self) -> Snapshot:
        return Snapshot("default", self.seq, self.epoch, self.rig, 0.0, self.character.rig.rest_positions,
                        0.0, self.trs(), self.character.metres_per_unit)

    def _main(self):
        poller = zmq.Poller()
        poller.register(self.router, zmq.POLLIN)
        while not self._stop.is_set():
            if not poller.poll(50):
                continue
            frames = self.router.recv_multipart()
            if not self.serve:
                continue
            body = msgpack.unpackb(frames[-1], raw=False)
            if body.get("op") == "snapshot":
                reply = Reply.ok(frames[:-1], body.get("id"), snapshot=self.snapshot().to_map())
            else:
                reply = Reply.ok(frames[:-1], body.get("id"), characters={"default": {}})
            self.router.send_multipart(reply)

    def publish(self, units=None, data=None, local=True, **header):
        """A pose frame (``trs/``, or ``pose/`` when not ``local``), ``t`` = 0.1 * its seq;
        ``units``, ``data`` and header fields replace the true ones."""
        self.seq += 1
        trs = self.trs()
        frame = PoseFrame("default", self.seq, self.epoch, 0.1 * self.seq, 0.1 * self.seq, (), self.rig.rig,
                          trs[:, 0:3].copy(), trs if local else None, self.character.metres_per_unit)
        topic, h, d = frame.encode()
        h = msgpack.unpackb(h, raw=False)
        if units is not None:
            h["units"] = units
        h.update(header)
        self.pub.send_multipart([topic, msgpack.packb(h), d if data is None else data])

    def heartbeat(self, local=True):
        self.pub.send_multipart(Heartbeat("default", self.seq, self.epoch, 0.0, self.rig.rig).encode(local=local))

    def close(self):
        self._stop.set()
        self._thread.join(5)
        self.router.close(0)
        self.pub.close(0)
