"""Vendor protocols: what a tablet needs beyond its report descriptor, one module per family.

Many tablets do not send what their descriptor describes (see ``docs/tablets.md``). A vendor
module knows its family's facts, each with its public source in the module docstring, and
turns them into a :class:`Protocol`: the descriptor to decode with (the device's, or a
replacement built from the device's parameters), a ``fix`` applied to every report before
decoding (as the Linux drivers' ``raw_event`` hooks do), the initialisation a live device
got, and notes saying what was decided and why.

- :func:`for_capture` decides from what a capture holds (vendor id if known, descriptor,
  the reports themselves);
- :func:`for_device` runs the vendor initialisation on an opened hidapi device;
- :func:`parser_name` names the parser a device would get, without opening it.

Modules: :mod:`.uclogic` (UC-Logic, Huion, Gaomon, XP-Pen, Ugee), :mod:`.kye` (KYE / Genius),
:mod:`.waltop`. A family not listed gets the descriptor alone (``generic``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

from . import kye, uclogic, waltop

FAMILIES = (uclogic, kye, waltop)


@dataclass
class Protocol:
    """How to decode one device: ``name`` (the parser name shown), ``descriptor`` (bytes to
    build the descriptor parser from), ``fix`` (bytes -> bytes or None, or None), ``init``
    (what was sent to a live device, one line each), ``notes`` (decisions, one line each)."""

    name: str
    descriptor: bytes
    fix: object = None
    init: list = field(default_factory=list)
    notes: list = field(default_factory=list)


def family_of(vid):
    """The vendor module whose family has this vendor id, or None."""
    return next((m for m in FAMILIES if vid in m.VENDOR_IDS), None)


def for_capture(vid, descriptor: bytes, reports) -> Protocol:
    """The protocol for a capture: ``vid`` may be None (a usbhid-dump has none), then every
    family's evidence rules are tried on the descriptor and the reports."""
    reports = list(reports)
    mods = (family_of(vid),) if vid is not None and family_of(vid) else FAMILIES if vid is None else ()
    for m in mods:
        p = m.for_capture(vid, descriptor, reports, Protocol)
        if p is not None:
            return p
    return Protocol("generic", descriptor)


def for_device(device, vid: int, pid: int, descriptor: bytes) -> Protocol:
    """The protocol for an opened live device (runs its family's initialisation)."""
    m = family_of(vid)
    p = m.for_device(device, vid, pid, descriptor, Protocol) if m is not None else None
    return p if p is not None else Protocol("generic", descriptor)


def parser_name(vid: int, pid: int) -> str:
    """What ``sketchx devices`` says about a device of a known family before opening it."""
    m = family_of(vid)
    return m.DESCRIBE if m is not None else "generic (from the report descriptor)"
