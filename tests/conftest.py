"""Shared fixtures. Third-party assets live in ../shared/assets (read-only, never copied)."""
from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _find_shared() -> Path | None:
    env = os.environ.get("SKETCHX_SHARED")
    candidates = [Path(env)] if env else []
    candidates += [ROOT.parent / "shared", ROOT / ".." / "shared"]
    for c in candidates:
        if (c / "assets").is_dir():
            return c.resolve()
    return None


SHARED = _find_shared()


def require_tools(*names: str, why: str) -> list:
    """The one policy for tests that need an outside program (``node``, ``npm``, ...): the
    paths of ``names``; when one is missing the test is skipped with a reason -- except in CI
    (``CI`` set, as ``.ci/run`` and CI services do), where it must run and so fails."""
    found = [shutil.which(n) for n in names]
    missing = [n for n, p in zip(names, found) if p is None]
    if missing:
        msg = f"{' and '.join(missing)} not installed: {why} (.ci/run installs {'them' if len(missing) > 1 else 'it'})"
        if os.environ.get("CI"):
            pytest.fail(msg + "; in CI these tests must run")
        pytest.skip(msg)
    return found


@pytest.fixture(scope="session", autouse=True)
def _private_data_home(tmp_path_factory):
    """Servers started by tests keep their default pose library in a folder of this run, never in
    the user's ``$XDG_DATA_HOME``."""
    old = os.environ.get("XDG_DATA_HOME")
    os.environ["XDG_DATA_HOME"] = str(tmp_path_factory.mktemp("data-home"))
    yield
    if old is None:
        os.environ.pop("XDG_DATA_HOME", None)
    else:
        os.environ["XDG_DATA_HOME"] = old


@pytest.fixture(scope="session")
def shared_assets() -> Path:
    """``../shared/assets``; tests that use it skip with a reason when it is absent."""
    if SHARED is None:
        pytest.skip("../shared/assets not found (set SKETCHX_SHARED to the shared/ folder)")
    return SHARED / "assets"


@pytest.fixture(scope="session")
def lee_perry_smith_path(shared_assets) -> Path:
    """Lee Perry-Smith head scan (CC-BY 3.0, shared/assets/lee-perry-smith/LICENSE.txt)."""
    p = shared_assets / "lee-perry-smith" / "LeePerrySmith.glb"
    if not p.exists():
        pytest.skip(f"{p} missing")
    return p


@pytest.fixture(scope="session")
def default_character():
    from characters import load_character
    return load_character("default")


@pytest.fixture(scope="session")
def curve_keys(tmp_path_factory) -> Path:
    """CurveZMQ key pairs written by ``sketchx keys``: ``server``, ``alice`` (authorised:
    ``clients/alice.key``) and ``mallory`` (not authorised)."""
    from sketchx.cli import main
    d = tmp_path_factory.mktemp("keys")
    assert main(["keys", "server", "alice", "mallory", "--dir", str(d)]) == 0
    clients = d / "clients"
    clients.mkdir()
    (clients / "alice.key").write_bytes((d / "alice.key").read_bytes())
    return d
