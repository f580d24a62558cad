"""The studio page's files: ``/`` (``index.html``) and ``/static/<path>``, from one folder.

Only regular files inside the folder are served (a path that resolves outside it, a NUL byte,
a name too long for the file system: 404); every response says ``Cache-Control: no-cache``,
so a page reloaded after an upgrade gets the new modules.
"""
from __future__ import annotations

from pathlib import Path

from aiohttp import web

#: The page's own files (``service/web/static``).
STATIC_DIR = Path(__file__).resolve().parent / "static"


class StaticFiles:
    """The routes of the page's files in ``root``."""

    def __init__(self, root=None):
        self.root = Path(root) if root else STATIC_DIR

    async def index(self, request):
        path = self.root / "index.html"
        if not path.is_file():
            raise web.HTTPNotFound(text="the studio page (service/web/static/index.html) is missing")
        return web.FileResponse(path, headers={"Cache-Control": "no-cache"})

    async def file(self, request):
        rel = request.match_info["path"]
        root = self.root.resolve()
        try:
            path = (root / rel).resolve()
            found = root in path.parents and path.is_file()
        except (ValueError, OSError):     # a NUL byte, a name too long for the file system
            found = False
        if not found:
            raise web.HTTPNotFound(text=f"no such file: /static/{rel[:200]}")
        return web.FileResponse(path, headers={"Cache-Control": "no-cache"})
