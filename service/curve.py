"""CurveZMQ for servers bound beyond loopback: key files, the ZAP handler, socket options.

libzmq's CURVE mechanism encrypts every connection and authenticates both ends; the server
side asks a ZAP handler which client keys may connect (pyzmq's
``zmq.auth.thread.ThreadAuthenticator``, reading the public certificates in a directory).
Key files are ZeroMQ's certificate format (``zmq.auth.create_certificates``): ``NAME.key``
holds the public key, ``NAME.key_secret`` both keys. ``sketchx keys`` writes them.

- server: :class:`CurveServer` (its secret certificate + the directory of authorised client
  public certificates); :meth:`CurveServer.serve` makes a socket a CURVE server;
  :meth:`CurveServer.own_client` authorises one more key pair, made in memory, for a client
  in the server's own process (the studio gateway of ``sketchx serve --http``).
- client: :class:`ClientKeys` (the server's public certificate + the client's secret
  certificate); :meth:`ClientKeys.apply` makes a socket a CURVE client of that server;
  :class:`HandshakeWatch` tells a client that the server refused its key.

An unknown client key gets no connection at all: the handshake fails and nothing is
delivered either way.
"""
from __future__ import annotations

import ipaddress
import os
import re
from dataclasses import dataclass
from pathlib import Path

import zmq

from .errors import CurveKeyError


def make_keys(directory, name: str) -> tuple:
    """Write ``NAME.key`` (public) and ``NAME.key_secret`` (secret, mode 0600) in ``directory``;
    returns their paths."""
    import zmq.auth
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    if not re.fullmatch(r"[A-Za-z0-9_.-]{1,64}", name):
        raise CurveKeyError(f"key name {name!r}: use 1-64 of A-Z a-z 0-9 _ . -")
    for p in (d / f"{name}.key", d / f"{name}.key_secret"):
        if p.exists():
            raise CurveKeyError(f"{p} exists (keys are never overwritten)")
    public, secret = zmq.auth.create_certificates(str(d), name)
    os.chmod(secret, 0o600)
    return Path(public), Path(secret)


def load_keys(path, *, secret: bool) -> tuple:
    """(public, secret or None) from a certificate file; CurveKeyError naming the file."""
    import zmq.auth
    try:
        public, sec = zmq.auth.load_certificate(str(path))
    except (OSError, ValueError) as e:
        raise CurveKeyError(f"{path}: not a readable ZeroMQ certificate ({e})") from None
    if public is None or len(public) != 40:
        raise CurveKeyError(f"{path}: no public-key in the certificate")
    if secret and (sec is None or len(sec) != 40):
        raise CurveKeyError(f"{path}: no secret-key (give the NAME.key_secret file)")
    return public, sec


class _AuthorisedKeys:
    """The ZAP handler's answer: is this client public key (z85 bytes) authorised? The keys
    of the clients directory, read once at start, plus the server process's own."""

    def __init__(self, keys):
        self.keys = set(keys)

    def callback(self, domain, key) -> bool:
        return key in self.keys


class CurveServer:
    """The server side: a secret certificate and the authorised client keys.

    ``clients``: a directory of client public certificates (``*.key``), read once here; only
    those connect (and the key pairs :meth:`own_client` made). Starts a ZAP handler thread on
    ``context`` (stop it with :meth:`close`).
    """

    def __init__(self, secret_file, clients, context=None):
        import zmq.auth
        from zmq.auth.thread import ThreadAuthenticator
        self.public, self.secret = load_keys(secret_file, secret=True)
        clients = Path(clients)
        if not clients.is_dir():
            raise CurveKeyError(f"{clients}: not a directory of authorised client keys")
        self.clients = clients
        try:
            self.authorised = _AuthorisedKeys(zmq.auth.load_certificates(str(clients)))
        except (OSError, ValueError) as e:
            raise CurveKeyError(f"{clients}: cannot read the client keys ({e})") from None
        self.auth = ThreadAuthenticator(context or zmq.Context.instance(), log=None)
        self.auth.start()
        self.auth.configure_curve_callback(domain="*", credentials_provider=self.authorised)

    def own_client(self) -> "ClientKeys":
        """A new client key pair, made in memory and authorised for this server's lifetime
        only: for a client in the server's own process (``sketchx serve --http``'s studio
        gateway). The secret never leaves the process; no key file is written or read."""
        public, secret = zmq.curve_keypair()
        self.authorised.keys.add(public)
        return ClientKeys(self.public, public, secret)

    def serve(self, socket) -> None:
        socket.curve_secretkey = self.secret
        socket.curve_publickey = self.public
        socket.curve_server = True

    def close(self) -> None:
        self.auth.stop()


@dataclass(frozen=True)
class ClientKeys:
    """The client side: the server's public key and this client's key pair (z85 bytes)."""

    server_public: bytes
    public: bytes
    secret: bytes

    @classmethod
    def load(cls, server_key, client_secret) -> "ClientKeys":
        """From the server's public certificate and this client's secret certificate."""
        server_public, _ = load_keys(server_key, secret=False)
        public, secret = load_keys(client_secret, secret=True)
        return cls(server_public, public, secret)

    def apply(self, socket) -> None:
        socket.curve_serverkey = self.server_public
        socket.curve_publickey = self.public
        socket.curve_secretkey = self.secret


class HandshakeWatch:
    """Watches a CURVE client socket's handshakes (a ZeroMQ socket monitor), so that a client
    can say *why* nothing answers: :meth:`refused` is the reason the server gave for refusing
    this client's key (its ZAP handler's status code), or None. libzmq does not reconnect
    after such a refusal, so it stands until the socket is replaced. Read it from the thread
    that uses the socket; :meth:`close` before closing the socket."""

    EVENTS = zmq.EVENT_HANDSHAKE_FAILED_AUTH | zmq.EVENT_HANDSHAKE_SUCCEEDED

    def __init__(self, socket):
        self.monitor = socket.get_monitor_socket(self.EVENTS)
        self._socket = socket
        self.failed = None        # the status code of the last refusal, until a handshake succeeds

    def refused(self) -> str | None:
        """Read the events so far; a message when the last handshake was refused, else None."""
        from zmq.utils.monitor import recv_monitor_message
        while self.monitor.poll(0):
            ev = recv_monitor_message(self.monitor)
            self.failed = ev["value"] if ev["event"] == zmq.EVENT_HANDSHAKE_FAILED_AUTH else None
        if self.failed is None:
            return None
        return (f"the server refused this client's CURVE key (ZAP status {self.failed}): its public key "
                "is not among the server's authorised client keys (--curve-clients)")

    def close(self) -> None:
        try:
            self._socket.disable_monitor()
        except zmq.ZMQError:
            pass
        self.monitor.close(0)


def is_loopback(endpoint: str) -> bool:
    """Whether an endpoint is reachable from this host only (loopback TCP, ipc, inproc)."""
    if not endpoint.startswith(("tcp://", "ws://", "udp://")):
        return endpoint.startswith(("ipc://", "inproc://"))
    host = endpoint.split("//", 1)[1].rsplit(":", 1)[0].strip("[]")
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # an interface name or host name: may be reachable from elsewhere
