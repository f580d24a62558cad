"""Fixtures the character tests share."""
from __future__ import annotations

import pytest


@pytest.fixture(scope="module")
def heads(default_character, lee_perry_smith_path, shared_assets):
    """The three heads issue 24's targets hold on: the default, Lee Perry-Smith, MakeHuman."""
    from characters.autorig import lee_perry_smith_character
    from characters.makehuman import makehuman_face
    return [default_character, lee_perry_smith_character(lee_perry_smith_path),
            makehuman_face(shared_assets / "makehuman")]
