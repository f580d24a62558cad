"""The hidapi source with simulated devices (no tablet needed), enumeration and
``sketchx devices``. The PenPartner capture is ODbL (linuxwacom wacom-hid-descriptors)."""
from __future__ import annotations

import subprocess
import sys

import pytest

from devices.errors import DeviceError
from devices.hid.enumerate import UDEV_HINT, device_node, list_tablets
from devices.hid.parsers import Intuos3Parser, Intuos10Parser
from devices.hid.source import HidTabletSource
from recordings.importers.hid_recorder import import_hid_recorder, read_hid_recording
from sketchx.cli import main

PENPARTNER = "tablets/hid/Wacom-PenPartner.hidrecord.txt"
CTL4100 = "tablets/hid/Wacom-Intuos-S-3rd-gen-CTL-4100.056A-0374.hid.bin"


class FakeHidDevice:
    """A hidapi device that delivers canned reports and records what was sent to it."""

    def __init__(self, reports, descriptor=b""):
        self.reports = list(reports)
        self.descriptor = descriptor
        self.features, self.nonblocking, self.closed = [], None, False

    def read(self, n, timeout_ms=0):
        return list(self.reports.pop(0))[:n] if self.reports else []

    def send_feature_report(self, data):
        self.features.append(bytes(data))
        return len(data)

    def get_report_descriptor(self):
        return list(self.descriptor)

    def set_nonblocking(self, v):
        self.nonblocking = v

    def close(self):
        self.closed = True


class Clock:
    def __init__(self, times):
        self.times = list(times)

    def __call__(self):
        return self.times.pop(0) if len(self.times) > 1 else self.times[0]


def test_penpartner_reports_through_the_source_give_the_importers_strokes(shared_assets):
    rec = read_hid_recording(shared_assets / PENPARTNER)
    times = [0.0] + [t for t, _ in rec.reports]          # open, then one reading per report
    dev = FakeHidDevice([d for _, d in rec.reports])
    src = HidTabletSource(device=dev, vid=rec.vid, pid=rec.pid, clock=Clock(times))
    got = []
    while dev.reports:
        got += src.poll(0.0)
    expected, _, _ = import_hid_recorder(shared_assets / PENPARTNER)
    # the importer also cancels a stroke left open at the end of the file; the live source doesn't
    assert [e.to_dict() for e in got] == [e.to_dict() for _, e in expected][:len(got)]
    assert len(got) >= len(expected) - 1 and dev.nonblocking == 1
    assert dev.features == [bytes([2, 2])]                       # PenStation2 mode report
    assert src.describe()["parser"] == "graphire" and src.reports == 874
    src.close()
    assert dev.closed and src.ended and src.poll() == []


def test_ctl472_gets_its_init_report_and_unknown_pens_use_their_descriptor(shared_assets):
    dev = FakeHidDevice([Intuos10Parser.build(x=7600, y=4750, pressure=1024, tip=True)])
    src = HidTabletSource(device=dev, vid=0x056A, pid=0x037A, clock=Clock([0.0, 0.5]))
    assert dev.features == [bytes([2, 2])]
    [down] = src.poll()
    assert (down.phase, down.x, down.y, down.t) == ("down", 0.5, 0.5, 0.5)
    assert down.pressure == pytest.approx(1024 / 2047)
    desc = (shared_assets / CTL4100).read_bytes()
    dev = FakeHidDevice([Intuos3Parser.build(x=15200, y=0, pressure=4095, tip=True)], descriptor=desc)
    src = HidTabletSource(device=dev, vid=0x1234, pid=0x0001, clock=Clock([0.0]))
    assert src.parser.name == "generic" and dev.features == []
    [down] = src.poll()
    assert (down.x, down.y, down.pressure) == (1.0, 1.0, 1.0)
    with pytest.raises(DeviceError, match="no report descriptor"):
        HidTabletSource(device=FakeHidDevice([]), vid=0x1234, pid=0x0002)


def test_list_tablets_filters_and_explains(tmp_path):
    devs = [
        {"path": b"/dev/hidraw-nope", "vendor_id": 0x056A, "product_id": 0x0374, "interface_number": 0,
         "usage_page": 0xFF0D, "usage": 1, "product_string": "Intuos S"},
        {"path": b"/dev/hidraw-x", "vendor_id": 0x046D, "product_id": 0xC52B, "interface_number": 0,
         "usage_page": 0x01, "usage": 2, "product_string": "a mouse"},
        {"path": b"1-2:1.0", "vendor_id": 0x1234, "product_id": 1, "interface_number": 1,
         "usage_page": 0x0D, "usage": 2, "product_string": "some pen"},
    ]
    found = list_tablets(devices=devs)
    assert [t.vidpid for t in found] == ["056a:0374", "1234:0001"]
    assert found[0].parser.startswith("intuos3") and found[1].parser.startswith("generic")
    assert "missing" in found[0].permission
    assert device_node(b"0001:0004:00") == "/dev/bus/usb/001/004"
    assert "uaccess" in UDEV_HINT


def test_sketchx_devices_without_tablets_exits_cleanly(capsys, monkeypatch):
    """No HID tablet and no evdev pen (whatever this machine has): exactly what it prints."""
    import json

    import devices.evdev_source
    import devices.hid.enumerate
    from devices.source import available_sources
    monkeypatch.setattr(devices.hid.enumerate, "list_tablets", lambda backend="auto": [])
    monkeypatch.setattr(devices.evdev_source, "list_pens", lambda: [])
    assert main(["devices"]) == 0
    assert capsys.readouterr().out == "no tablets found\nsources: " + ", ".join(available_sources()) + "\n"
    assert main(["devices", "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == {"hid": [], "evdev": [], "sources": available_sources()}


def test_sketchx_devices_as_a_subprocess():
    r = subprocess.run([sys.executable, "-m", "sketchx.cli", "devices"], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0, r.stderr
    assert "sources: " in r.stdout


class FakeHidModule:
    """Stands in for ``hid`` / ``hidraw``: enumerate() and device()."""

    def __init__(self, infos, reports):
        self.infos, self.reports, self.opened = infos, reports, []

    def enumerate(self):
        return list(self.infos)

    def device(self):
        mod = self

        class Dev(FakeHidDevice):
            def open_path(self, path):
                if path == b"/dev/hidraw-denied":
                    raise OSError("open failed")
                mod.opened.append(path)

        return Dev(self.reports)


def test_open_by_path_and_by_default(monkeypatch):
    import devices.hid.enumerate as en
    import devices.hid.source as hs
    infos = [{"path": b"/dev/hidraw-denied", "vendor_id": 0x046D, "product_id": 1, "usage_page": 1},
             {"path": b"/dev/hidraw-pen", "vendor_id": 0x056A, "product_id": 0x0374, "interface_number": 0,
              "usage_page": 0xFF0D, "usage": 1, "product_string": "Intuos S"}]
    fake = FakeHidModule(infos, [Intuos3Parser.build(x=7600, y=4750, pressure=100, tip=True)])
    monkeypatch.setattr(hs, "hid_module", lambda backend: fake)
    monkeypatch.setattr(en, "hid_module", lambda backend: fake)
    src = HidTabletSource()                                     # the first supported tablet
    assert fake.opened == [b"/dev/hidraw-pen"] and src.vidpid == "056a:0374"
    assert [e.phase for e in src.poll()] == ["down"]
    src = HidTabletSource("/dev/hidraw-pen")
    assert src.parser.name == "intuos3"
    with pytest.raises(DeviceError, match="no device at path"):
        HidTabletSource("/dev/hidraw-gone")
    with pytest.raises(DeviceError, match="cannot open .*udev"):
        HidTabletSource("/dev/hidraw-denied")
    fake.infos = infos[:1]
    with pytest.raises(DeviceError, match="no tablets found"):
        HidTabletSource()


def test_evdev_source_without_pens_says_so(monkeypatch):
    import devices.evdev_source as es
    monkeypatch.setattr(es, "list_pens", lambda: [])
    with pytest.raises(DeviceError, match="no pen devices found"):
        es.EvdevSource()
