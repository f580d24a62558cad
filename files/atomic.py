"""Atomic file writes: a temporary file beside the target, fsynced, renamed over it.

One writer for every file the project writes whole: the character pipeline's (manifests, setups,
meshes, weights, pose and animation files, glTF exports, cached rest meshes) and the recordings
the CLI imports or exports (:func:`write_whole`). A failed write leaves the old file
as it was and no temporary file behind. Files get the mode a plain ``open(path, "w")`` would
give them (``0o666`` less the process umask), not ``mkstemp``'s private ``0o600``.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path


def current_umask() -> int:
    """The process umask (read without changing it where the OS allows)."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    old = os.umask(0o022)       # no way to read it without setting it elsewhere
    os.umask(old)
    return old


def temporary_beside(final) -> Path:
    """A new empty temporary file in ``final``'s folder with the umask's mode for new files."""
    final = Path(final)
    folder = final.parent if str(final.parent) else Path(".")
    fd, tmp = tempfile.mkstemp(prefix=f".{final.name}.", suffix=".tmp", dir=folder)
    try:
        os.fchmod(fd, 0o666 & ~current_umask())
    finally:
        os.close(fd)
    return Path(tmp)


def write_all(writers, sync: bool = True) -> None:
    """Write several files all-or-nothing: ``writers`` is ``[(final_path, write(tmp_path)), ...]``;
    every file is written to its temporary first, then all are renamed in order (put the file that
    names the others last)."""
    temps = []
    try:
        for final, write in writers:
            tmp = temporary_beside(final)
            temps.append((tmp, Path(final)))
            write(tmp)
            if sync:
                with open(tmp, "rb+") as f:
                    os.fsync(f.fileno())
        for tmp, final in temps:
            os.replace(tmp, final)
    finally:
        for tmp, _ in temps:
            if tmp.exists():
                tmp.unlink()


def write_bytes_atomic(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (never half-written)."""
    path = Path(path)
    write_all([(path, lambda p: p.write_bytes(data))])
    return path


def write_whole(path, write):
    """``write(tmp_path)`` into a temporary file beside ``path``, renamed into place only when
    complete: a failed write leaves no partial file. Returns what ``write`` returned."""
    result = []
    write_all([(path, lambda tmp: result.append(write(tmp)))])
    return result[0]


__all__ = ["current_umask", "temporary_beside", "write_all", "write_bytes_atomic", "write_whole"]
