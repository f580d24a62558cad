"""The studio's HTTP API (``docs/studio.md``): ``/api/session``, ``/api/character/<name>``
(and its ``/state``), ``/api/poses``, ``/api/animation/<name>`` and ``/api/export.glb``.

Each is a request to the server through the gateway's upstream link; a server error becomes
an HTTP error with a JSON body (:meth:`HttpApi._call`). Exports sample the keys' animation in
a worker thread, at most ``limits.max_busy`` at once (more: 503), and stop between frames when
their client goes away. :class:`HttpApi` is a part of :class:`service.web.gateway.Gateway`
(a mixin).
"""
from __future__ import annotations

import asyncio
import functools
import math
import threading

from aiohttp import web

from core.errors import CoreError

from ..client import ServiceError
from .page_session import dumps


def json_error(cls, body: dict, *args):
    """An aiohttp HTTP error ``cls`` with a JSON ``body``."""
    return cls(*args, text=dumps(body), content_type="application/json")


class HttpApi:
    """The ``/api/*`` routes (see the module)."""

    async def api_session(self, request):
        return web.json_response(await self._call(self._session()))

    async def api_character(self, request):
        name = request.match_info["name"]
        ch = await self.character(name)
        key = (name, self._characters[name][0])
        text = self._described.get(key)
        if text is None:
            from .character_json import describe
            text = await self._loop.run_in_executor(self._work, lambda: dumps(describe(name, ch)))
            self._described[key] = text
        return web.Response(text=text, content_type="application/json")

    async def api_state(self, request):
        return web.json_response(await self._call(self._state(request.match_info["name"])))

    async def api_poses(self, request):
        c = request.query.get("character", "default")
        body = await self._call(self.request("list_poses", character=c))
        return web.json_response({"character": c, "poses": body["poses"], "keys": body["keys"]})

    async def _call(self, coro):
        """Await a server request; its error becomes an HTTP error with a JSON body."""
        try:
            return await coro
        except TimeoutError as e:   # no reply, or the server refused the gateway's CURVE key
            raise json_error(web.HTTPServiceUnavailable, {"error": str(e)})
        except ServiceError as e:
            cls = web.HTTPNotFound if e.code == "unknown_character" else web.HTTPBadRequest
            raise json_error(cls, {"error": e.message, "code": e.code, "field": e.field}) from None

    @staticmethod
    def _fps(request) -> float:
        raw = request.query.get("fps", "30")
        try:
            fps = float(raw)
        except ValueError:
            fps = math.nan
        if not math.isfinite(fps) or not 0 < fps <= 1000:
            raise json_error(web.HTTPBadRequest, {"error": f"fps: expected a number in (0, 1000], got {raw!r}",
                                                  "field": "fps"})
        return fps

    async def _animation(self, name: str, fps: float, finish):
        """``finish(character, keys, times, positions)`` of the session's keys sampled at
        ``fps`` (computed and finished in one worker: the busy slot covers both), or a 409 when
        there are no keys, a 413 when they make too many frames."""
        from core.animation import Animation
        from characters.gltf_build import animation_positions
        ch = await self.character(name)
        keys = (await self._call(self.request("keys", character=name)))["keys"]
        if not keys:
            raise json_error(web.HTTPConflict, {"error": f"character {name!r} has no keys (set_key first)"})
        try:
            anim = Animation(tuple((k["time"], k["pose"]) for k in keys), fps=fps)
        except CoreError as e:     # keys the server holds that no animation plays (an old library)
            raise json_error(web.HTTPConflict, {"error": f"the keys of {name!r} do not play: {e}"}) from None
        frames = anim.duration * fps + 2
        if not frames <= self.limits.max_frames:
            n = int(min(frames, 1e18))
            raise json_error(web.HTTPRequestEntityTooLarge,
                             {"error": f"{anim.duration:g} s of keys at {fps:g} fps is {n} frames; at most "
                                       f"{self.limits.max_frames} per request (ask a lower fps)",
                              "field": "fps", "code": "limit"}, self.limits.max_frames, n)

        def work(stop):
            return finish(ch, keys, *animation_positions(ch, anim, fps, stop=stop))
        return await self._busy_work(work)

    async def _busy_work(self, fn, *args):
        """``fn(*args, stop=...)`` in a worker thread, at most ``limits.max_busy`` at once (more:
        503); stopped between frames when the client goes away (the handler is cancelled)."""
        if self._busy.locked():
            raise json_error(web.HTTPServiceUnavailable, {"error": "the studio is busy with other exports; "
                                                                   "try again", "code": "busy"})
        stop = threading.Event()
        async with self._busy:
            self.exports += 1
            fut = self._loop.run_in_executor(self._work, functools.partial(fn, *args, stop=stop.is_set))
            try:
                return await asyncio.shield(fut)
            except asyncio.CancelledError:
                stop.set()
                await asyncio.wait([fut])        # the slot is free once the work has stopped
                if not fut.cancelled() and isinstance(fut.exception(), InterruptedError):
                    self.exports_stopped += 1
                raise

    async def api_animation(self, request):
        name, fps = request.match_info["name"], self._fps(request)

        def body(ch, keys, times, positions):
            return dumps({"character": name, "fps": fps, "times": [float(t) for t in times],
                          "positions": positions.reshape(len(times), -1).tolist(),
                          "keys": [k["time"] for k in keys]})
        text = await self._animation(name, fps, body)
        return web.Response(text=text, content_type="application/json")

    async def api_export(self, request):
        from characters.gltf_export import build          # (metres, from the source glTF if any)
        from characters.gltf_build import glb_bytes
        name, fps = request.query.get("character", "default"), self._fps(request)
        data = await self._animation(name, fps, lambda ch, keys, times, positions: glb_bytes(
            build(ch, times, positions, animation_name="sketchx-studio")))
        return web.Response(body=data, content_type="model/gltf-binary",
                            headers={"Content-Disposition": f'attachment; filename="{name}.glb"'})
