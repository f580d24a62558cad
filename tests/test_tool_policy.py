"""The one policy for tests that need an outside program (tests/conftest.py ``require_tools``)."""
import pytest

from tests.conftest import require_tools


def test_a_missing_program_skips_on_a_developer_machine(monkeypatch):
    monkeypatch.delenv("CI", raising=False)
    with pytest.raises(pytest.skip.Exception, match="no-such-program-x not installed: why"):
        require_tools("no-such-program-x", why="why")


def test_a_missing_program_fails_in_ci(monkeypatch):
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception, match="in CI these tests must run"):
        require_tools("no-such-program-x", why="why")


def test_present_programs_are_found(monkeypatch):
    monkeypatch.setenv("CI", "true")
    assert all(require_tools("sh", why="a shell"))
