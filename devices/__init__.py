"""Input sources: everything that turns some input into :mod:`core.events` events.

- :mod:`devices.source` -- the ``Source`` interface and the entry-point registry
  (group ``sketchx.sources``).
- :mod:`devices.hid` -- pen tablets over hidapi (descriptor parsing, per-model parsers, the
  matching table, enumeration, the source).
- :mod:`devices.evdev_decode` / :mod:`devices.evdev_source` -- Linux input devices.
- :mod:`devices.browser` -- browser pointer events from the UI connection.
- :mod:`recordings.source` -- a recording or capture file played back.
- :mod:`devices.pen`, :mod:`devices.area` -- pen reports -> strokes, tablet area -> canvases.

Imports only ``core`` (``recordings.source`` also reads through ``recordings``).
"""
