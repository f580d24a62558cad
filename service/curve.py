"""CurveZMQ for servers bound beyond loopback: key files, the ZAP handler, socket options.

libzmq's CURVE mechanism encrypts every connection and authenticates both ends; the server
side asks a ZAP handler which client keys may connect (pyzmq's
``zmq.auth.thread.ThreadAuthenticator``, reading the public certificates in a directory).
Key files are ZeroMQ's certificate format (``zmq.auth.create_certificates``): ``NAME.key``
holds the public key, ``NAME.key_secret`` both keys. ``sketchx keys`` writes them.

- server: :class:`CurveServer` (its secret certificate + the directory of authorised client
  public certificates); :meth:`CurveServer.serve` makes a socket a CURVE server.
- client: :class:`ClientKeys` (the server's public certificate + the client's secret
  certificate); :meth:`ClientKeys.apply` makes a socket a CURVE client of that server.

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


class CurveServer:
    """The server side: a secret certificate and the authorised client keys.

    ``clients``: a directory of client public certificates (``*.key``); only those connect.
    Starts a ZAP handler thread on ``context`` (stop it with :meth:`close`).
    """

    def __init__(self, secret_file, clients, context=None):
        from zmq.auth.thread import ThreadAuthenticator
        self.public, self.secret = load_keys(secret_file, secret=True)
        clients = Path(clients)
        if not clients.is_dir():
            raise CurveKeyError(f"{clients}: not a directory of authorised client keys")
        self.clients = clients
        self.auth = ThreadAuthenticator(context or zmq.Context.instance(), log=None)
        self.auth.start()
        self.auth.configure_curve(domain="*", location=str(clients))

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
