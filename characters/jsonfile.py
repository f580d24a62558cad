"""Reading a JSON object from a file with errors that name the file and the problem.

One reader for every JSON format of the project (character manifests and setups, pose and
animation files). ``error(path, problem)`` builds the caller's own exception type.
"""
from __future__ import annotations

import json
from pathlib import Path


def read_json_object(path, error) -> dict:
    """Parse the JSON object in ``path``; syntax errors name line and column."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error(path, "file not found (no such file or directory)") from None
    except UnicodeDecodeError as e:
        raise error(path, f"not UTF-8 text ({e.reason} at byte {e.start})") from None
    except OSError as e:
        raise error(path, f"cannot read ({e})") from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        raise error(path, f"malformed JSON at line {e.lineno}, column {e.colno}: {e.msg}") from None
    if not isinstance(doc, dict):
        raise error(path, f"expected a JSON object, got {type(doc).__name__}")
    return doc
