"""Recordings: the crash-safe file format (:mod:`recordings.format`), importers of real
captures and JSON lines (:mod:`recordings.importers`) and deterministic replay
(:mod:`recordings.replay`). See ``docs/recording-format.md``.

Imports ``core``; the importers decode through the device parsers in ``devices``.
"""
