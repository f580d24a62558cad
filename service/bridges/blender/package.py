"""Build the installable zip of the Blender add-on ``sketchx_live``.

The zip holds one folder, ``sketchx_live/``, with the add-on's modules: Blender's
Edit > Preferences > Add-ons > Install from Disk (or ``bpy.ops.preferences.addon_install``)
takes it as it is. No third-party code is in it: pyzmq and msgpack are installed into
Blender's own Python by the add-on's "Install dependencies" button (``deps.py``).
"""
from __future__ import annotations

import zipfile
from pathlib import Path

ADDON = Path(__file__).resolve().parent / "sketchx_live"
NAME = "sketchx_live"


def addon_files() -> list:
    """The add-on's source files (no caches)."""
    return sorted(p for p in ADDON.rglob("*.py") if "__pycache__" not in p.parts)


def build_zip(out) -> Path:
    """Write the add-on zip to ``out`` (deterministic: fixed timestamps, sorted entries)."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp")
    with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as z:
        for path in addon_files():
            info = zipfile.ZipInfo(f"{NAME}/{path.relative_to(ADDON).as_posix()}", date_time=(2020, 1, 1, 0, 0, 0))
            info.external_attr = 0o644 << 16
            info.compress_type = zipfile.ZIP_DEFLATED
            z.writestr(info, path.read_bytes())
    tmp.replace(out)
    return out
