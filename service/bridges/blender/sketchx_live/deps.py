"""pyzmq and msgpack for Blender's own Python.

Blender ships its own Python without them. :func:`install` runs Blender's interpreter
(``sys.executable``) as ``python -m pip install --target DIR pyzmq msgpack`` (after
``python -m ensurepip`` when pip is missing), into ``DIR`` = the user's
``scripts/modules`` folder, which Blender puts on ``sys.path`` at start-up; the folder is also
added to ``sys.path`` at once, so no restart is needed. Nothing is installed at import time.
"""
import importlib
import os
import subprocess
import sys

PACKAGES = ("pyzmq", "msgpack")
MODULES = ("zmq", "msgpack")


def default_target() -> str:
    """The user's ``scripts/modules`` folder of this Blender."""
    import bpy
    return os.path.join(bpy.utils.user_resource("SCRIPTS"), "modules")


def add_to_path(target: str) -> None:
    if target and os.path.isdir(target) and target not in sys.path:
        sys.path.append(target)
        importlib.invalidate_caches()


def missing() -> list:
    """Names of the modules that cannot be imported now."""
    out = []
    for name in MODULES:
        try:
            importlib.import_module(name)
        except ImportError:
            out.append(name)
    return out


def install(target: str = None, force: bool = False) -> str:
    """Install the missing packages into ``target``; returns a one-line report.

    Raises ``RuntimeError`` with pip's last lines when pip fails.
    """
    target = target or default_target()
    add_to_path(target)
    if not force and not missing():
        return "pyzmq and msgpack already importable"
    py = sys.executable
    if subprocess.run([py, "-m", "pip", "--version"], capture_output=True).returncode != 0:
        r = subprocess.run([py, "-m", "ensurepip", "--upgrade"], capture_output=True, text=True)
        if r.returncode != 0:
            raise RuntimeError(f"ensurepip failed: {r.stderr[-1000:]}")
    os.makedirs(target, exist_ok=True)
    r = subprocess.run([py, "-m", "pip", "install", "--disable-pip-version-check", "--no-input",
                        "--upgrade", "--target", target, *PACKAGES], capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"pip install {' '.join(PACKAGES)} failed: {(r.stderr or r.stdout)[-1500:]}")
    add_to_path(target)
    still = missing()
    if still:
        raise RuntimeError(f"installed into {target}, but {', '.join(still)} still cannot be imported")
    return f"installed {' and '.join(PACKAGES)} into {target}"
