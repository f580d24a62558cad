"""Helpers of the gateway tests: a page stand-in over aiohttp's WebSocket client.

No browser here (the Playwright tests are ``test_studio_page*.py``): these drive the gateway
the way the page does, with the JSON messages of ``docs/studio.md``. Every wait has a timeout.
"""
from __future__ import annotations

import asyncio
import json

import aiohttp


def stroke_messages(canvas: str, *, n: int = 16, t0_ms: float = 1000.0, pointer: int = 1,
                    character: str = "default", bend: float = 0.3, pointer_type: str = "mouse"):
    """One canvas stroke as the page's pointer messages (down, moves, up), ids ``p<i>``."""
    out = []
    for i in range(n):
        u = i / (n - 1)
        event = "pointerdown" if i == 0 else "pointerup" if i == n - 1 else "pointermove"
        out.append({"type": "pointer", "event": event, "pointerId": pointer, "pointerType": pointer_type,
                    "timeStamp": t0_ms + 16.0 * i, "surface": "canvas", "canvas": canvas,
                    "x": 0.1 + 0.8 * u, "y": 0.5 + bend * (u - u * u) * 4 - bend / 2,
                    "pressure": 0.5, "character": character, "id": f"p{pointer}-{i}"})
    return out


class Page:
    """A WebSocket connection to ``/ws``; collects every message the gateway sends."""

    def __init__(self, url: str):
        self.url = url
        self.messages = []
        self._taken = set()

    async def __aenter__(self):
        self.session = aiohttp.ClientSession()
        self.ws = await self.session.ws_connect(self.url + "ws")
        self.hello = await self.next("hello")
        return self

    async def __aexit__(self, *exc):
        await self.ws.close()
        await self.session.close()

    async def send(self, msg) -> None:
        await self.ws.send_str(msg if isinstance(msg, str) else json.dumps(msg))

    async def _read(self, timeout: float):
        m = await self.ws.receive(timeout=timeout)
        if m.type != aiohttp.WSMsgType.TEXT:
            raise AssertionError(f"expected a text frame, got {m.type} {m.data!r}")
        msg = json.loads(m.data)
        self.messages.append(msg)
        return msg

    async def _find(self, pred, timeout: float, what: str):
        """The first message not yet taken for which ``pred`` holds (read more if needed)."""
        for i, msg in enumerate(self.messages):
            if i not in self._taken and pred(msg):
                self._taken.add(i)
                return msg
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout
        while True:
            left = deadline - loop.time()
            if left <= 0:
                raise AssertionError(f"no {what} within {timeout} s; last: {self.messages[-5:]}")
            try:
                msg = await self._read(left)
            except asyncio.TimeoutError:
                continue
            if pred(msg):
                self._taken.add(len(self.messages) - 1)
                return msg

    async def next(self, kind: str, timeout: float = 20.0, **match):
        """The first message (not yet taken) of ``type`` ``kind`` whose fields equal ``match``."""
        return await self._find(lambda m: m.get("type") == kind and all(m.get(k) == v for k, v in match.items()),
                                timeout, f"{kind!r} message matching {match}")

    async def reply(self, mid, timeout: float = 20.0):
        """The ``ack`` / ``error`` / ``reply`` / ``pong`` answering message id ``mid``."""
        return await self._find(lambda m: m.get("type") in ("ack", "error", "reply", "pong") and m.get("id") == mid,
                                timeout, f"answer to {mid!r}")

    async def state(self, character: str, pred, timeout: float = 20.0):
        """The first ``state`` message of ``character`` whose state satisfies ``pred``."""
        return await self._find(lambda m: m.get("type") == "state" and m.get("character") == character
                                and pred(m["state"]), timeout, f"state of {character}")
