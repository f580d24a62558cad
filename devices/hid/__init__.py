"""Pen tablets over hidapi: report descriptors, per-model report parsers, the model table,
enumeration and the :class:`~devices.hid.source.HidTabletSource`."""
