"""One error family for the service: the server, its protocol and its clients."""
from __future__ import annotations

from core.errors import SketchxError


class ServiceError(SketchxError):
    """Base of the service's errors. Raised as such by a client when the server answered
    ``ok: false``: ``code``, ``field`` and ``message`` from its reply."""

    def __init__(self, code, message, field=None):
        self.code, self.field, self.message = code, field, message
        super().__init__(f"{code}: {message}" + (f" (field {field})" if field else ""))


class ProtocolError(ServiceError):
    """A message that does not follow the protocol; names the frame/field and the problem.
    ``request_id``: the ``id`` of a request body that was a readable map (echoed in the reply)."""

    request_id = None

    def __init__(self, field: str, problem: str, code: str = "malformed"):
        self.code, self.field, self.message, self.problem = code, field, problem, problem
        SketchxError.__init__(self, f"{field}: {problem}")


class EndpointError(ServiceError, ValueError):
    """An endpoint string is not of a form the service binds or connects to."""

    def __init__(self, endpoint: str, problem: str):
        self.code, self.field, self.message, self.endpoint = "bad_endpoint", "endpoint", problem, endpoint
        SketchxError.__init__(self, f"endpoint {endpoint!r}: {problem}")


class Forbidden(ServiceError):
    """A path a client may not use (``service.files``); the message never tells whether the
    file exists."""

    def __init__(self, message: str):
        self.code, self.field, self.message = "forbidden", None, message
        SketchxError.__init__(self, message)


class CurveKeyError(ServiceError):
    """A CurveZMQ key file is missing or not a ZeroMQ certificate (names the file)."""

    def __init__(self, message: str):
        self.code, self.field, self.message = "bad_key", None, message
        SketchxError.__init__(self, message)


class CurveRefused(ServiceError, TimeoutError):
    """The server refused this client's CURVE key during the handshake (its ZAP handler does
    not authorise it): no reply will come. A ``TimeoutError`` too, raised as soon as the
    refusal is seen, so code that waits for a reply fails at once with the reason."""

    def __init__(self, message: str):
        super().__init__("curve_refused", message)


class Rejected(ServiceError):
    """An event or request the posing server refuses: the ``code``, ``message`` and ``field``
    of the error reply (command socket) or of the counted rejection (events socket)."""
