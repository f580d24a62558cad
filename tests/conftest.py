"""Shared fixtures. Third-party assets live in ../shared/assets (read-only, never copied)."""
from __future__ import annotations

import os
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
