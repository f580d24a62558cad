"""What the posing server publishes, fanned out to every page the gateway serves.

Messages come from the upstream link's SUB thread (``service/web/upstream.py``) and are handed
to the gateway's asyncio loop (:meth:`Fanout._post`): a pose frame becomes every page's latest
pose of that character (latest only: a page that reads slowly skips frames, never falls
behind); a rig change is broadcast; an event echo answers the page that sent it
(``echoes.answer``) and, for an accepted sample, becomes the ``sample`` message every page
draws (``echoes.sample_message``); after a stroke ends or a command, the character's pose state
(``state`` with the overlay) is sent to every page, at most :data:`STATE_RATE` times a second.
:class:`Fanout` is a part of :class:`service.web.gateway.Gateway` (a mixin).
"""
from __future__ import annotations

import asyncio
import logging

from ..client import ServiceError
from ..protocol import EventEcho, Heartbeat, PoseFrame, RigChanged
from .echoes import answer, sample_message
from .page_session import dumps

log = logging.getLogger("sketchx.studio")

#: At most this many ``state`` messages per second per character.
STATE_RATE = 30.0


class Fanout:
    """The server's messages to the pages (see the module)."""

    def _post(self, msg) -> None:
        self._call_soon(self._on_update, msg)

    def _call_soon(self, fn, *args) -> None:
        loop = self._loop
        if loop is not None and not loop.is_closed():
            try:
                loop.call_soon_threadsafe(fn, *args)
            except RuntimeError:  # the loop closed meanwhile
                pass

    def _on_update(self, msg) -> None:
        try:
            if isinstance(msg, PoseFrame):
                out = {"type": "pose", "character": msg.character, "seq": msg.seq, "t": msg.t,
                       "positions": msg.positions.reshape(-1).tolist(), "changed": list(msg.changed),
                       "units": msg.units}      # metres per character unit: lengths shown in mm
                if msg.limited:         # the regions the reach limits held back, and by how much
                    out["limited"] = {str(k): float(v) for k, v in msg.limited.items()}
                text = dumps(out)
                self._latest[msg.character] = text
                for page in list(self._pages.values()):
                    page.send_pose(msg.character, text)
            elif isinstance(msg, EventEcho):
                self._on_echo(msg)
            elif isinstance(msg, RigChanged):
                self._characters.pop(msg.character, None)
                self._broadcast({"type": "rig", "character": msg.character, "rig": msg.rig})
            elif isinstance(msg, Heartbeat):
                pass
        except Exception:  # never let one message stop the stream
            log.exception("studio gateway: cannot forward %r", msg)

    def _broadcast(self, msg) -> None:
        text = dumps(msg)
        for page in list(self._pages.values()):
            page.send(text)

    def _on_echo(self, echo: EventEcho) -> None:
        e = echo.event
        page = self._pages.get(e.get("source"))
        if page is not None:
            answer(page, echo)
        if not echo.accepted:
            return
        if e.get("kind") == "sample":
            hit = self._characters.get(echo.character)
            self._broadcast(sample_message(echo, hit[1].setup if hit is not None else None, self._strokes))
            if hit is None:
                self._warm(echo.character)      # (the layout of the next echoes needs it)
            if e.get("phase") in ("up", "cancel"):
                self._state_changed(echo.character)
        elif e.get("kind") == "command":
            self._state_changed(echo.character)

    def _warm(self, name: str) -> None:
        """Load a character in the background (the sample echoes' canvas layout needs it)."""
        if name in self._warming or name in self._characters:
            return
        self._warming.add(name)

        async def load():
            try:
                await self.character(name)
            except Exception as e:  # noqa: BLE001 -- best effort; the next echo tries again
                log.debug("cannot load %s for echoes: %s", name, e)
            finally:
                self._warming.discard(name)
        asyncio.ensure_future(load())

    def _state_changed(self, character: str) -> None:
        if not self._pages:
            return
        for follower, leader in self._leaders.items():   # retargeted onto its followers too
            if leader == character and follower != character:
                self._state_changed(follower)
        if character in self._state_tasks:
            self._state_again.add(character)
            return
        self._state_tasks[character] = asyncio.ensure_future(self._state_loop(character))

    async def _state_loop(self, character: str):
        try:
            while True:
                self._state_again.discard(character)
                try:
                    state = await self._state(character)
                except (ServiceError, TimeoutError) as e:
                    log.warning("studio gateway: state of %s: %s", character, e)
                else:
                    self._broadcast({"type": "state", "character": character, "state": state})
                await asyncio.sleep(1.0 / STATE_RATE)
                if character not in self._state_again:
                    return
        finally:
            self._state_tasks.pop(character, None)
