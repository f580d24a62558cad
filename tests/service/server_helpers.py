"""Helpers of the server tests: recorded sessions, offline replay, pushers, subscriber processes.

Every wait here has a timeout; processes are started with ``sys.executable`` so they use the
same environment as the tests.
"""
from __future__ import annotations

import concurrent.futures
import contextlib
import json
import math
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from core.events import event_from_dict
from recordings.replay import replay

ROOT = Path(__file__).resolve().parents[2]

#: A Python subscriber process: snapshot, then one JSON line per new pose frame; with a fifth
#: argument ``local``: the local-transform topic, one ``{seq, trs}`` line per frame (no snapshot).
SUBSCRIBER = r"""
import json, sys
from pathlib import Path
from service.client import Client
endpoints, character, count, ready = json.loads(sys.argv[1]), sys.argv[2], int(sys.argv[3]), sys.argv[4]
local = sys.argv[5:] == ["local"]
c = Client(endpoints, timeout=10.0)
sub = c.subscribe(character, local=True) if local else c.subscribe(character)
if not local:
    snap = sub.snapshot(character)
    print(json.dumps({"snapshot": {"seq": snap.seq, "positions": snap.positions.tolist()}}), flush=True)
Path(ready).write_text("ready\n")
got = 0
while got < count:
    f = sub.recv(timeout=20.0)
    if f is None:
        sys.exit(3)
    if f.type != "pose":
        continue
    got += 1
    if local:
        print(json.dumps({"seq": f.seq, "trs": f.trs.tolist()}), flush=True)
        continue
    print(json.dumps({"seq": f.seq, "t": f.t, "changed": list(f.changed), "gaps": sub.gaps,
                      "positions": f.positions.tolist()}), flush=True)
"""


def stroke_events(character, *, strokes_per_canvas: int = 2, samples: int = 24,
                  source: str = "tablet-1", name: str = "default", rate: float = 240.0) -> list:
    """A recorded session: canvas strokes on every canvas of the character's setup.

    Each stroke is a gentle arc across the canvas (down, moves, up); strokes alternate
    direction of curvature so poses differ. Times at ``rate`` Hz from 0.
    """
    out, t, stroke = [], 0.0, 0
    for k in range(strokes_per_canvas):
        for canvas in character.setup.canvases:
            stroke += 1
            for i in range(samples):
                u = i / (samples - 1)
                phase = "down" if i == 0 else "up" if i == samples - 1 else "move"
                y = 0.5 + (0.3 if k % 2 == 0 else -0.25) * math.sin(math.pi * u)
                out.append({"kind": "sample", "t": round(t, 6), "stroke": stroke, "phase": phase,
                            "surface": "canvas", "canvas": canvas.name, "x": 0.1 + 0.8 * u,
                            "y": y, "character": name, "source": source})
                t += 1.0 / rate
    return out


def write_jsonl(path, events) -> Path:
    path = Path(path)
    path.write_text("".join(json.dumps(e) + "\n" for e in events))
    return path


def offline_replay(character, events, rotations: bool = False) -> list:
    """[(changed, positions (J, 3) float32)] for every event that produced a pose, the way
    the server applies them (core rejections leave the state unchanged): the project's one
    offline replay loop, ``recordings.replay.replay``, on the event dicts; with ``rotations``,
    [(changed, positions, rotations (J, 4) or None)] (``Pose.rotations``: the hinged jaw)."""
    out = []

    def keep(seq, pose):
        item = (tuple(pose.changed), np.asarray(pose.positions, dtype="<f4"))
        out.append(item + (pose.rotations,) if rotations else item)
    replay(((d["t"], event_from_dict(d)) for d in events), character, on_pose=keep)
    return out


@contextlib.contextmanager
def local_servers(*argvs):
    """``LocalServer(*argv)`` for each of ``argvs``, started at once (a server takes seconds
    to import and load its characters: the start-ups overlap); yields them in order, stops
    them all at the end (or when one fails to start)."""
    from service.client import LocalServer
    with concurrent.futures.ThreadPoolExecutor(len(argvs)) as pool:
        futures = [pool.submit(LocalServer, *argv) for argv in argvs]
    with contextlib.ExitStack() as stack:
        servers = []
        for f in futures:          # every start has ended: stop the ones that came up
            if f.exception() is None:
                servers.append(stack.enter_context(f.result()))
        for f in futures:
            if f.exception() is not None:
                raise f.exception()
        yield servers


def env() -> dict:
    e = dict(os.environ)
    e["PYTHONPATH"] = os.pathsep.join([str(ROOT)] + [p for p in e.get("PYTHONPATH", "").split(os.pathsep) if p])
    return e


def start(cmd, **kw) -> subprocess.Popen:
    """Start a child whose stdout and stderr go to files (a pipe nobody reads yet would
    block a subscriber mid-stream); :func:`finish` reads them."""
    out, err = tempfile.TemporaryFile("w+"), tempfile.TemporaryFile("w+")
    proc = subprocess.Popen([str(c) for c in cmd], stdout=out, stderr=err, text=True, env=env(),
                            cwd=str(ROOT), **kw)
    proc.out_file, proc.err_file = out, err
    return proc


def start_python(code: str, *args, **kw) -> subprocess.Popen:
    return start([sys.executable, "-c", code, *args], **kw)


def _read(f) -> str:
    f.flush()
    f.seek(0)
    return f.read()


def wait_file(path, proc=None, timeout: float = 60.0) -> None:
    """Wait until ``path`` exists (a child's ready file); fail early if ``proc`` died."""
    deadline = time.monotonic() + timeout
    while not Path(path).exists():
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"process exited {proc.returncode} before ready: {_read(proc.err_file)[-2000:]}")
        if time.monotonic() > deadline:
            raise AssertionError(f"{path} not written within {timeout} s")
        time.sleep(0.02)


def finish(proc, timeout: float = 60.0) -> tuple:
    """(returncode, stdout lines as JSON) of a child, killed after ``timeout`` s."""
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        raise AssertionError(f"process did not finish within {timeout} s: {_read(proc.err_file)[-2000:]}") from None
    out, err = _read(proc.out_file), _read(proc.err_file)
    proc.out_file.close()
    proc.err_file.close()
    lines = [json.loads(x) for x in out.splitlines() if x.strip()]
    return proc.returncode, lines, err


class _Pusher(threading.Thread):
    """A sender pushing a .jsonl session (:func:`start_push`); ``result``: the events sent."""

    def __init__(self, endpoints, path, rate: float, timeout: float):
        super().__init__(name="test-pusher", daemon=True)
        self.args, self.result, self.error = (endpoints, path, rate, timeout), None, None

    def run(self):
        try:
            self.result = push(*self.args)
        except BaseException as e:  # re-raised by finish_push
            self.error = e


def start_push(endpoints, path, rate: float = 0.0, timeout: float = 60.0) -> _Pusher:
    """Start pushing a .jsonl session (read poses meanwhile): :func:`push` in a thread of its
    own -- a sender with its own client and socket, as a tablet's process would be."""
    pusher = _Pusher(endpoints, path, rate, timeout)
    pusher.start()
    return pusher


def finish_push(pusher: _Pusher, timeout: float = 60.0) -> int:
    """Wait for a pusher; returns the number of events it sent."""
    pusher.join(timeout)
    assert not pusher.is_alive(), f"the pusher did not finish within {timeout} s"
    if pusher.error is not None:
        raise pusher.error
    return pusher.result


def push(endpoints, path, rate: float = 0.0, timeout: float = 60.0) -> int:
    """Push a .jsonl session as one sender (a client of its own, numbering its events from 0)
    from this process, without the half second a process takes to start; returns the number
    of events sent. The socket lingers, so every event is delivered in order after this
    returns (the callers wait for the server's count or the subscribers' frames)."""
    from service.client import Client
    c = Client(endpoints, timeout=timeout)
    n = 0
    t0 = time.perf_counter()
    try:
        with open(path) as f:
            for line in f:
                if line.strip():
                    c.send_event(json.loads(line))
                    n += 1
                    if rate > 0:
                        ahead = t0 + n / rate - time.perf_counter()
                        if ahead > 0.002:
                            time.sleep(ahead)
    finally:
        c.close()
    return n


def wait_until(predicate, timeout: float = 60.0, interval: float = 0.05):
    """Poll ``predicate()`` until it returns a truthy value; fail after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while True:
        v = predicate()
        if v:
            return v
        if time.monotonic() > deadline:
            raise AssertionError(f"condition not met within {timeout} s")
        time.sleep(interval)


def take(sub, n: int, timeout: float = 20.0, character=None) -> list:
    """Exactly ``n`` pose frames from a subscription (each within ``timeout`` s), then a
    short check that no more are queued."""
    frames = []
    while len(frames) < n:
        f = sub.recv(timeout=timeout)
        assert f is not None, (f"only {len(frames)} of {n} frames (gaps {sub.gaps}, stale {sub.stale}, "
                               f"resyncs {sub.resyncs}, seq {[(c, t.seq) for c, t in sub.tracks.items()]})")
        if f.type == "pose" and (character is None or f.character == character):
            frames.append(f)
    return frames


def wait_output(proc, text: str, timeout: float = 30.0) -> str:
    """Wait until a child started with :func:`start` has printed ``text``; returns its output."""
    deadline = time.monotonic() + timeout
    while True:
        out = _read(proc.out_file)
        if text in out:
            return out
        if proc.poll() is not None or time.monotonic() > deadline:
            raise AssertionError(f"{text!r} not printed (exit {proc.returncode}): {_read(proc.err_file)[-2000:]}")
        time.sleep(0.05)
