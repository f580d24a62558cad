"""Helpers of the gateway's hardening tests: raw HTTP and WebSocket clients that do what a
hostile peer does (wrong Host, half-open connections, a WebSocket that never reads).

Everything goes over real loopback TCP sockets; every wait has a timeout.
"""
from __future__ import annotations

import base64
import json
import os
import socket
import struct
import urllib.parse


def address(url: str) -> tuple:
    u = urllib.parse.urlsplit(url)
    return u.hostname, u.port


def http_get(url: str, path: str, headers=None, timeout: float = 20.0) -> tuple:
    """``(status, headers {lower name: value}, body bytes)`` of one GET with exactly ``headers``
    (``Host`` included: the caller's, or the URL's)."""
    host, port = address(url)
    hdrs = {"Host": f"{host}:{port}", "Connection": "close", **(headers or {})}
    req = f"GET {path} HTTP/1.1\r\n" + "".join(f"{k}: {v}\r\n" for k, v in hdrs.items() if v is not None) + "\r\n"
    with socket.create_connection((host, port), timeout=timeout) as s:
        s.sendall(req.encode("latin-1"))
        data = b""
        while True:
            chunk = s.recv(65536)
            if not chunk:
                break
            data += chunk
    head, _, body = data.partition(b"\r\n\r\n")
    lines = head.decode("latin-1").split("\r\n")
    status = int(lines[0].split()[1])
    out = {}
    for line in lines[1:]:
        k, _, v = line.partition(":")
        out[k.strip().lower()] = v.strip()
    if out.get("transfer-encoding") == "chunked":
        body = _unchunk(body)
    return status, out, body


def _unchunk(data: bytes) -> bytes:
    out = b""
    while data:
        size, _, rest = data.partition(b"\r\n")
        n = int(size.split(b";")[0], 16)
        if n == 0:
            break
        out += rest[:n]
        data = rest[n + 2:]
    return out


class RawWebSocket:
    """A WebSocket client on a plain socket (``rcvbuf``: a small receive buffer, for a page that
    reads slowly or never). Sends masked text frames; reads only when asked."""

    def __init__(self, url: str, rcvbuf: int | None = None, headers=None, timeout: float = 20.0):
        host, port = address(url)
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        if rcvbuf:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
        s.settimeout(timeout)
        s.connect((host, port))
        key = base64.b64encode(os.urandom(16)).decode()
        hdrs = {"Host": f"{host}:{port}", "Upgrade": "websocket", "Connection": "Upgrade",
                "Sec-WebSocket-Key": key, "Sec-WebSocket-Version": "13", **(headers or {})}
        s.sendall((f"GET /ws HTTP/1.1\r\n" + "".join(f"{k}: {v}\r\n" for k, v in hdrs.items()) + "\r\n").encode())
        head = b""
        while b"\r\n\r\n" not in head:
            chunk = s.recv(1)
            if not chunk:
                break
            head += chunk
        self.status = int(head.split(b" ", 2)[1]) if head else 0
        self.sock = s

    def send_text(self, text: str) -> None:
        payload = text.encode()
        n = len(payload)
        head = bytes([0x81])
        if n < 126:
            head += bytes([0x80 | n])
        elif n < 65536:
            head += bytes([0x80 | 126]) + struct.pack(">H", n)
        else:
            head += bytes([0x80 | 127]) + struct.pack(">Q", n)
        mask = os.urandom(4)
        masked = bytes(b ^ mask[i % 4] for i, b in enumerate(payload)) if n < 4096 else _mask(payload, mask)
        self.sock.sendall(head + mask + masked)

    def send_json(self, msg) -> None:
        self.send_text(json.dumps(msg))

    def close(self) -> None:
        self.sock.close()


def _mask(payload: bytes, mask: bytes) -> bytes:
    import numpy as np
    a = np.frombuffer(payload, np.uint8)
    m = np.resize(np.frombuffer(mask, np.uint8), len(a))
    return (a ^ m).tobytes()


def read_close_code(sock, limit: int = 64 * 1024 * 1024):
    """Read server frames until a close frame (its code) or the end of the stream (None).
    Reads as fast as the socket gives (the gateway waits only so long for a slow page)."""
    buf = bytearray()
    i = 0                                   # start of the next unparsed frame
    while len(buf) < limit:
        try:
            chunk = sock.recv(1 << 20)
        except OSError:
            chunk = b""
        if not chunk:
            return None
        buf += chunk
        while i + 2 <= len(buf):
            op, n, head = buf[i] & 0x0F, buf[i + 1] & 0x7F, 2
            if n == 126:
                if i + 4 > len(buf):
                    break
                n, head = struct.unpack(">H", buf[i + 2:i + 4])[0], 4
            elif n == 127:
                if i + 10 > len(buf):
                    break
                n, head = struct.unpack(">Q", buf[i + 2:i + 10])[0], 10
            if i + head + n > len(buf):
                break
            if op == 0x8:
                return struct.unpack(">H", buf[i + head:i + head + 2])[0] if n >= 2 else None
            i += head + n
    return None
