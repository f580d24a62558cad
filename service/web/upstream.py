"""The gateway's link to the posing server's ZeroMQ sockets (the gateway is a client).

ZeroMQ sockets are not thread-safe, so every use of the request/push client happens in one
worker thread, which also keeps a page's events and commands in the order it sent them
(:meth:`Upstream.request`, :meth:`Upstream.push`, awaited from the gateway's asyncio loop).
A second thread reads the SUB socket (``service.client.Subscription``: late-joiner safe,
latest only, with the event echoes) and hands each message to the loop; when the server says
nothing for :data:`QUIET_AFTER` seconds it subscribes again.
"""
from __future__ import annotations

import asyncio
import concurrent.futures
import functools
import logging
import threading
import time

from ..client import Client, ServiceError
from ..protocol import RigChanged

log = logging.getLogger("sketchx.studio")

#: Seconds without a message on the SUB socket (the server heartbeats every second) after
#: which the gateway subscribes again.
QUIET_AFTER = 5.0


class Upstream:
    """The request/push client and the subscription of one gateway.

    Parameters
    ----------
    endpoints : ``service.protocol.Endpoints`` of the server
    timeout : seconds to wait for a reply
    curve : ``service.curve.ClientKeys`` or None (used on every socket)
    """

    def __init__(self, endpoints, timeout: float, curve=None):
        self.endpoints, self.timeout, self.curve = endpoints, timeout, curve
        self._client = Client(endpoints, timeout=timeout, curve=curve)
        self._zmq = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="sketchx-gw-zmq")
        self._stopping = threading.Event()
        self._thread = None

    async def request(self, op: str, **fields) -> dict:
        """A request to the server from the ZeroMQ thread (raises ServiceError, TimeoutError)."""
        call = functools.partial(self._client.request, op, timeout=self.timeout, **fields)
        return await asyncio.get_running_loop().run_in_executor(self._zmq, call)

    async def push(self, events) -> None:
        """Push event maps on the events socket, in order."""
        def push():
            for e in events:
                self._client.send_event(e)
        await asyncio.get_running_loop().run_in_executor(self._zmq, push)

    def listen(self, post, loaded) -> None:
        """Read the SUB socket in a thread of its own: ``post(msg)`` for each message (and a
        snapshot after a rig change), ``loaded(name)`` for each character on (re)subscribing."""
        self._thread = threading.Thread(target=self._listen, args=(post, loaded), name="sketchx-gw-sub",
                                        daemon=True)
        self._thread.start()

    def _listen(self, post, loaded):
        client = Client(self.endpoints, timeout=self.timeout, curve=self.curve)
        sub = None
        try:
            while not self._stopping.is_set():
                try:
                    if sub is None:
                        sub = client.subscribe(None, latest_only=True, echoes=True,
                                               wait_connected=min(2.0, self.timeout))
                        for name in client.status()["characters"]:
                            post(sub.resync(name).as_frame())
                            loaded(name)
                    msg = sub.recv(timeout=0.1)
                    if msg is None and time.monotonic() - sub.heard > QUIET_AFTER:
                        # no heartbeat for seconds: a server gone, or a frame over MAXMSGSIZE
                        # made libzmq drop the connection for good -- subscribe again
                        log.warning("studio gateway: the posing server said nothing for %.0f s; "
                                    "subscribing again", time.monotonic() - sub.heard)
                        sub.close()
                        sub = None
                        continue
                except (TimeoutError, ServiceError) as e:
                    log.warning("studio gateway: the posing server does not answer (%s); retrying", e)
                    self._stopping.wait(1.0)
                    continue
                if msg is None:
                    continue
                post(msg)
                if isinstance(msg, RigChanged):
                    post(sub.snapshot(msg.character).as_frame())
        finally:
            if sub is not None:
                sub.close()
            client.close()

    def stop(self) -> None:
        """Tell the SUB thread to end (at once; :meth:`close` waits for it)."""
        self._stopping.set()

    def close(self) -> None:
        """Stop the SUB thread and wait for it, then close the client (after a request in flight)."""
        self._stopping.set()
        if self._thread is not None:
            self._thread.join(5)
        self._zmq.submit(self._client.close).result(self.timeout + 5)
        self._zmq.shutdown(wait=True)
