"""Which files a client may make the server read or write (``record``, ``load_character``).

Off by default: a server started without ``--allow-load DIR`` loads only ``default`` and
the characters the operator named on its command line, and without ``--allow-record DIR``
records only to ``--record FILE``. With them, a path from a client must resolve (symlinks
followed) inside one of the directories and name a **regular file** (no FIFO, device or
directory: opening a FIFO would hang the single-threaded loop) of bounded size. For a
character manifest, the files it refers to (``mesh``, ``setup``, ``weights.path``) are
held to the same rule. A path that is outside, missing, not regular or too large gets the
same ``forbidden`` error, so a client cannot probe which files exist.

Recordings go to new files only (an existing file is never overwritten); a relative path
is taken inside the first ``--allow-record`` directory.
"""
from __future__ import annotations

import json
import os
import stat
from pathlib import Path

from .errors import Forbidden

#: Largest file a client may make the server load (bytes; ``--max-load-bytes``).
MAX_LOAD_BYTES = 256 << 20
#: Largest recording a client may make the server write (bytes; ``--max-record-bytes``).
MAX_RECORD_BYTES = 4 << 30


def _inside(path: str, dirs) -> bool:
    return any(os.path.commonpath([path, d]) == d for d in dirs)


class FileAccess:
    """The operator's policy. ``load_dirs`` / ``record_dirs``: directories (empty: off)."""

    def __init__(self, load_dirs=(), record_dirs=(), *, max_load_bytes: int = MAX_LOAD_BYTES,
                 max_record_bytes: int = MAX_RECORD_BYTES):
        self.load_dirs = [os.path.realpath(d) for d in load_dirs]
        self.record_dirs = [os.path.realpath(d) for d in record_dirs]
        self.max_load_bytes, self.max_record_bytes = max_load_bytes, max_record_bytes

    def describe(self) -> dict:
        return {"load": list(self.load_dirs), "record": list(self.record_dirs)}

    def readable(self, spec: str) -> Path:
        """The resolved path of a character file a client named; :class:`Forbidden` otherwise."""
        if not self.load_dirs:
            raise Forbidden("loading files is off on this server (the operator allows it with "
                            "--allow-load DIR)")
        path = self._regular(spec)
        if path.suffix.lower() == ".json":
            for ref in _manifest_refs(path, self.max_load_bytes):
                try:
                    self._regular(str(path.parent / ref))
                except Forbidden as e:
                    raise Forbidden(f"{spec[:200]!r} refers to {e}") from None
        return path

    def _regular(self, spec: str) -> Path:
        why = (f"{spec[:200]!r} is not a regular file of at most {self.max_load_bytes} bytes inside "
               f"the allowed directories")
        real = os.path.realpath(spec)
        if not _inside(real, self.load_dirs):
            raise Forbidden(why)
        try:
            st = os.stat(real)
        except (OSError, ValueError):
            raise Forbidden(why) from None
        if not stat.S_ISREG(st.st_mode) or st.st_size > self.max_load_bytes:
            raise Forbidden(why)
        return Path(real)

    def writable(self, spec: str) -> Path:
        """Where a client's ``record`` may write: a new file inside an allowed directory."""
        if not self.record_dirs:
            raise Forbidden("recording on request is off on this server (the operator allows it "
                            "with --allow-record DIR)")
        if "\0" in spec:
            raise Forbidden("a path with a NUL byte")
        p = spec if os.path.isabs(spec) else os.path.join(self.record_dirs[0], spec)
        real = os.path.realpath(p)
        if not _inside(os.path.dirname(real), self.record_dirs):
            raise Forbidden(f"{spec[:200]!r} is not inside the allowed recording directories")
        if os.path.lexists(real):
            raise Forbidden(f"{spec[:200]!r} exists (recordings go to new files)")
        return Path(real)


def _manifest_refs(path: Path, limit: int) -> list:
    """The files a character manifest refers to (unreadable manifests: none; the loader then
    reports the problem)."""
    try:
        with open(path, "rb") as f:
            doc = json.loads(f.read(limit + 1))
    except (OSError, ValueError, RecursionError):
        return []
    if not isinstance(doc, dict):
        return []
    refs = []
    mesh = doc.get("mesh")
    refs.append(mesh if isinstance(mesh, str) else mesh.get("path") if isinstance(mesh, dict) else None)
    refs.append(doc.get("setup"))
    w = doc.get("weights")
    refs.append(w.get("path") if isinstance(w, dict) else None)
    return [r for r in refs if isinstance(r, str)]


class BoundedRecorder:
    """A recording writer that stops (``OSError``) once the file would pass ``max_bytes``."""

    def __init__(self, writer, max_bytes: int):
        self.writer, self.max_bytes = writer, max_bytes

    def write(self, event_dict, received) -> None:
        f = self.writer._f
        if f is not None and f.tell() > self.max_bytes:
            raise OSError(27, f"recording reached its limit of {self.max_bytes} bytes")
        self.writer.write(event_dict, received)

    def close(self) -> None:
        self.writer.close()
