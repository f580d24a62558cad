"""Every example of ``docs/integrations.md`` runs as written: each fenced ``bash`` and ``python``
block is taken from the page and executed, in a scratch folder laid out like the repository
(the bundled demo session, a copy of the Godot project), with ``sketchx`` on PATH. The only
change made to the text: the ports 5570 (the server's base) and 39539 (the VMC target) become
free ones, so parallel runs do not collide. Blocks ending in ``&`` run in the background as the
page says; the ``import bpy`` block runs in the project's bpy environment
(``tests/characters/test_gltf_blender.py``), Godot in Debian's ``godot3-server``, and the demo
session is pushed once, in real time, while every receiver listens.
"""
from __future__ import annotations

import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.characters.test_gltf_blender import blender_python  # noqa: F401  (fixture)
from tests.conftest import require_tools

from .server_helpers import ROOT, env

DOC = ROOT / "docs" / "integrations.md"
FENCE = re.compile(r"^(?P<indent>[ ]*)```(?P<lang>bash|python)\n(?P<body>.*?)^(?P=indent)```$", re.M | re.S)


def doc_blocks(text: str) -> list:
    """[(language, code)] of the page's fenced bash and python blocks, in order, dedented."""
    out = []
    for m in FENCE.finditer(text):
        indent = len(m.group("indent"))
        lines = [line[indent:] if line[:indent].strip() == "" else line for line in m.group("body").splitlines()]
        out.append((m.group("lang"), "\n".join(lines).strip() + "\n"))
    return out


def _free_tcp_base() -> int:
    for _ in range(200):
        base = 20000 + int.from_bytes(os.urandom(2), "big") % 30000
        socks = []
        try:
            for p in range(base, base + 3):
                s = socket.socket()
                s.bind(("127.0.0.1", p))
                socks.append(s)
            return base
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise AssertionError("no three free consecutive TCP ports")


def _free_udp() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Shell:
    """Runs the page's blocks in ``cwd`` with ``sketchx`` on PATH; keeps their output."""

    def __init__(self, cwd: Path, blender: str):
        self.cwd, self.blender = cwd, blender
        bin_dir = cwd / ".bin"
        bin_dir.mkdir()
        shim = bin_dir / "sketchx"
        shim.write_text(f"#!/bin/sh\nexec {sys.executable} -m sketchx \"$@\"\n")
        shim.chmod(0o755)
        self.env = env()
        self.env["PATH"] = f"{bin_dir}{os.pathsep}{self.env['PATH']}"
        # the add-on's dependencies land in Blender's user folder: kept between runs
        self.env["BLENDER_USER_RESOURCES"] = str(ROOT / ".cache" / "blender-doc-user")
        self.procs = []

    def start(self, lang: str, code: str, name: str) -> subprocess.Popen:
        out = open(self.cwd / f"{name}.out", "w+")
        if lang == "python":
            py = self.blender if "import bpy" in code else sys.executable
            (self.cwd / f"{name}.py").write_text(code)
            cmd = [py, f"{name}.py"]
        else:
            code = re.sub(r"\s&\s*(#.*)?$", "", code.strip())        # the page's '&': we hold the process
            cmd = ["bash", "-c", "exec " + code.replace("\\\n", " ")]
        p = subprocess.Popen(cmd, cwd=self.cwd, env=self.env, stdout=out, stderr=subprocess.STDOUT, text=True)
        p.out_file, p.name = out, name
        self.procs.append(p)
        return p

    def run(self, lang: str, code: str, name: str, timeout: float = 120) -> str:
        p = self.start(lang, code, name)
        rc = p.wait(timeout=timeout)
        text = self.output(p)
        assert rc == 0, f"{name} exited {rc}:\n{code}\n{text[-3000:]}"
        return text

    @staticmethod
    def output(p) -> str:
        p.out_file.seek(0)
        return p.out_file.read()

    def wait_for(self, p, pattern: str, timeout: float = 60) -> str:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            text = self.output(p)
            if re.search(pattern, text):
                return text
            assert p.poll() is None, f"{p.name} exited {p.returncode} before {pattern!r}:\n{text[-3000:]}"
            time.sleep(0.1)
        raise AssertionError(f"{p.name}: no {pattern!r} within {timeout} s:\n{self.output(p)[-3000:]}")

    def finish(self, p, timeout: float = 60) -> str:
        rc = p.wait(timeout=timeout)
        text = self.output(p)
        assert rc == 0, f"{p.name} exited {rc}:\n{text[-3000:]}"
        return text

    def close(self):
        for p in self.procs:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
                try:
                    p.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    p.kill()
            p.out_file.close()


def test_the_page_lists_the_examples_this_test_runs():
    blocks = doc_blocks(DOC.read_text())
    assert [lang for lang, _ in blocks] == ["bash", "bash", "python", "bash", "bash", "python", "bash",
                                            "bash", "bash", "bash"]


def test_every_example_in_integrations_md_runs_as_written(tmp_path, blender_python):  # noqa: F811
    godot, = require_tools("godot3-server", why="the page's Godot example runs in it (Debian godot3-server)")
    base, udp = _free_tcp_base(), _free_udp()
    text = DOC.read_text().replace("5570", str(base)).replace("39539", str(udp))
    (serve, push, subscriber, addon, export, blender, vmc, godot_rig, godot_run, bridge) = doc_blocks(text)
    assert "import bpy" in blender[1] and godot_run[1].startswith("godot3-server")
    (tmp_path / "sketchx" / "data").mkdir(parents=True)
    shutil.copy(ROOT / "sketchx" / "data" / "demo_session.jsonl", tmp_path / "sketchx" / "data")
    shutil.copytree(ROOT / "service" / "bridges" / "godot", tmp_path / "service" / "bridges" / "godot",
                    ignore=shutil.ignore_patterns("rig.json", ".import", "*.jsonl"))
    sh = Shell(tmp_path, blender_python)
    try:
        server = sh.start(*serve, "serve")
        deadline = time.monotonic() + 60
        while not (tmp_path / "server.ready").exists():
            assert server.poll() is None and time.monotonic() < deadline, sh.output(server)
            time.sleep(0.1)
        ready = json.loads((tmp_path / "server.ready").read_text())
        assert ready["endpoints"]["events"][0] == f"tcp://127.0.0.1:{base}"

        sh.run(*addon, "addon")
        assert (tmp_path / "sketchx_live.zip").is_file()
        sh.run(*export, "export")
        assert (tmp_path / "face.glb").is_file()
        out = sh.run(*vmc, "vmc")                                   # --duration 2
        assert json.loads(out.splitlines()[0])["ready"] is True
        sh.run(*godot_rig, "godot-rig")
        assert (tmp_path / "service" / "bridges" / "godot" / "rig.json").is_file()

        py_sub = sh.start(*subscriber, "subscriber")
        blend = sh.start(*blender, "blender")
        gd = sh.start(*godot_run, "godot")
        sh.wait_for(gd, rf"listening on UDP {udp} with 29 bones")
        vmc_bridge = sh.start(*bridge, "bridge")
        sh.wait_for(vmc_bridge, r'"ready": true')
        sh.wait_for(blend, r"(?i)import finished", timeout=180)     # the glTF importer is done
        time.sleep(1.0)                                             # ... and the add-on connected
        out = sh.run(*push, "push")
        assert f"published 468 events to tcp://127.0.0.1:{base} as character 'default'" in out

        assert "baked" in sh.finish(blend, timeout=120)
        godot_out = sh.finish(gd, timeout=60)
        assert re.search(r"recorded 457 frames|stream ended: \d+ frames", godot_out), godot_out
        sh.finish(py_sub, timeout=60)                               # 5 s after the last frame
        vmc_bridge.send_signal(signal.SIGTERM)
        summary = json.loads(sh.finish(vmc_bridge).splitlines()[-1])
        # (sketchx serve publishes one frame per batch of events read together: the count
        # depends on timing)
        assert summary["frames"] > 100 and summary["blend_frames"] == 0, summary      # --no-blend
        assert summary["gaps"] == 0, summary
        # (UDP: a loaded machine drops some datagrams while Blender and Godot run side by side;
        # completeness is tests/service/test_bridge_godot.py's, here the example must work)
        got = len((tmp_path / "service" / "bridges" / "godot" / "poses.jsonl").read_text().splitlines())
        assert got > summary["frames"] // 2, (got, summary)
    finally:
        sh.close()
