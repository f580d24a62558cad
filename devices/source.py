"""The ``Source`` interface and the registry of sources.

A source turns some input (a pen tablet, a kernel input device, a browser connection, a
recorded file) into :mod:`core.events` events. It is polled: ``poll(timeout)`` returns the
events that arrived (possibly none) without blocking longer than ``timeout`` seconds;
``ended`` says a finite source (a file) has nothing more. ``describe()`` is a small JSON-able
dict written into recording headers.

Sources are found by name through the Python entry-point group ``sketchx.sources``; third
parties add theirs in their own ``pyproject.toml``::

    [project.entry-points."sketchx.sources"]
    mypen = "mypackage.pen:MyPenSource"

A registered class is called as ``cls(**options)`` (``options`` are strings from the command
line, e.g. ``path``); it should accept and convert them.
"""
from __future__ import annotations

import abc
import importlib
import inspect
import time
from importlib.metadata import entry_points

from .errors import DeviceError, SourceNotFound

GROUP = "sketchx.sources"

#: The built-in sources, also declared as entry points in pyproject.toml. Listed here too so
#: a source checkout that was never pip-installed still finds them.
BUILTIN = {
    "hid": "devices.hid.source:HidTabletSource",
    "evdev": "devices.evdev_source:EvdevSource",
    "browser": "devices.browser:BrowserSource",
    "recorded": "recordings.source:RecordedSource",
}


class Source(abc.ABC):
    """One input of events. Subclasses implement :meth:`poll` and :meth:`describe`."""

    #: registry name
    kind = "source"
    #: True once a finite source has delivered everything
    ended = False

    @abc.abstractmethod
    def poll(self, timeout: float = 0.0) -> list:
        """Events that arrived, waiting at most ``timeout`` seconds (0: don't wait)."""

    @abc.abstractmethod
    def describe(self) -> dict:
        """A JSON-able description: at least ``{"kind": ..., "id": ...}``."""

    def close(self) -> None:
        """Release the device or file. Safe to call twice."""

    def events(self, timeout: float = 0.05, duration: float | None = None):
        """Iterate events until the source ends (or ``duration`` seconds have passed)."""
        deadline = None if duration is None else time.monotonic() + duration
        while not self.ended:
            if deadline is not None and time.monotonic() >= deadline:
                return
            yield from self.poll(timeout)

    def __iter__(self):
        return self.events()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class DeviceSource(Source):
    """A source reading an opened device (``self.device``, with ``close()``)."""

    device = None

    def close(self) -> None:
        """Release the device once; the source has then ended."""
        if self.device is not None:
            try:
                self.device.close()
            finally:
                self.device = None
                self.ended = True


def _registered() -> dict:
    found = dict(BUILTIN)
    for ep in entry_points(group=GROUP):
        found[ep.name] = ep.value
    return found


def available_sources() -> dict:
    """``{name: "module:Class"}`` of every registered source (built-ins and entry points)."""
    return dict(sorted(_registered().items()))


def source_class(name: str):
    """The class registered under ``name``."""
    reg = _registered()
    if name not in reg:
        raise SourceNotFound(f"no source named {name!r} (known: {', '.join(sorted(reg))})")
    target = reg[name]
    modname, _, attr = target.partition(":")
    try:
        obj = importlib.import_module(modname)
        for part in attr.split("."):
            obj = getattr(obj, part)
    except (ImportError, AttributeError) as e:
        raise DeviceError(f"source {name!r}: cannot load {target!r}: {e}") from e
    return obj


def open_source(name: str, **options) -> Source:
    """Instantiate the source registered under ``name`` with ``options``; an option the
    source does not take (a misspelling) is a :class:`DeviceError` naming it and the known ones."""
    cls = source_class(name)
    try:
        params = inspect.signature(cls).parameters
    except (TypeError, ValueError):     # no signature to read: let the call decide
        params = None
    if params is not None and not any(p.kind is p.VAR_KEYWORD for p in params.values()):
        unknown = sorted(set(options) - set(params))
        if unknown:
            raise DeviceError(f"source {name!r}: unknown option{'s' * (len(unknown) > 1)} "
                              f"{', '.join(unknown)} (known: {', '.join(sorted(params))})")
    try:
        return cls(**options)
    except TypeError as e:
        raise DeviceError(f"source {name!r}: bad options {sorted(options)}: {e}") from e
