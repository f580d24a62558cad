"""The floors of the house (``docs/architecture.md``): imports point down only, no cycles.

Every module's imports are read with ``ast`` -- module-level and function-local alike -- and
resolved to the project's own modules (``from pkg import name`` names the submodule
``pkg.name`` when there is one, else ``pkg`` itself). Two rules:

- each part imports only the parts below it (:data:`MAY_IMPORT`);
- no import cycle between modules, however long (a cycle of two is two modules that
  import each other).
"""
from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: What each part may import, besides itself. ``sketchx`` (the command line) is the top floor;
#: ``core`` (no I/O) and ``files`` (the atomic writer) are the lowest.
MAY_IMPORT = {
    "core": set(),
    "files": set(),
    "devices": {"core", "files"},
    "recordings": {"core", "files", "devices"},
    "characters": {"core", "files"},
    "service": {"core", "files", "devices", "recordings", "characters"},
    "sketchx": {"core", "files", "devices", "recordings", "characters", "service"},
}


def _modules() -> dict:
    """{dotted module name: path} of every module of the parts."""
    out = {}
    for part in MAY_IMPORT:
        for path in sorted((ROOT / part).rglob("*.py")):
            rel = path.relative_to(ROOT).with_suffix("")
            names = list(rel.parts)
            if names[-1] == "__init__":
                names = names[:-1]
            out[".".join(names)] = path
    return out


def _is_package(path: Path) -> bool:
    return path.name == "__init__.py"


def _resolve(name: str, modules: dict):
    """The project module ``name`` is, or lies in (None when it is not ours)."""
    while name and name not in modules:
        name = name.rpartition(".")[0]
    return name or None


def imports_of(module: str, path: Path, modules: dict) -> set:
    """(target module, line) pairs: every project module ``module`` imports, anywhere in it."""
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    package = module if _is_package(path) else module.rpartition(".")[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                target = _resolve(alias.name, modules)
                if target:
                    found.add((target, node.lineno))
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - (node.level - 1)]
                origin = ".".join(base + ([node.module] if node.module else []))
            else:
                origin = node.module or ""
            for alias in node.names:
                target = _resolve(f"{origin}.{alias.name}", modules)
                if target == _resolve(origin, modules) or target is None:
                    target = _resolve(origin, modules)
                if target:
                    found.add((target, node.lineno))
    return {(t, line) for t, line in found if t != module}


def _graph() -> dict:
    modules = _modules()
    return {m: imports_of(m, p, modules) for m, p in modules.items()}, modules


def test_parts_import_only_the_floors_below():
    graph, modules = _graph()
    assert {m.split(".")[0] for m in modules} == set(MAY_IMPORT)
    breaches = []
    for m, targets in graph.items():
        part = m.split(".")[0]
        for t, line in sorted(targets):
            other = t.split(".")[0]
            if other != part and other not in MAY_IMPORT[part]:
                breaches.append(f"{modules[m].relative_to(ROOT)}:{line}: {part} imports {t}")
    assert not breaches, "imports that point up or sideways:\n" + "\n".join(breaches)


def _cycles(edges: dict) -> list:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index, low, on, stack, out, counter = {}, {}, set(), [], [], [0]
    for root in edges:
        if root in index:
            continue
        work = [(root, iter(sorted(edges[root])))]
        index[root] = low[root] = counter[0]
        counter[0] += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter[0]
                    counter[0] += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(edges.get(w, ())))))
                    break
                if w in on:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on.discard(w)
                        comp.append(w)
                        if w == v:
                            break
                    if len(comp) > 1:
                        out.append(sorted(comp))
    return out


def test_no_import_cycles():
    graph, modules = _graph()
    edges = {m: {t for t, _ in targets} for m, targets in graph.items()}
    cycles = _cycles(edges)
    lines = []
    for comp in cycles:
        members = set(comp)
        for m in comp:
            for t, line in sorted(graph[m]):
                if t in members:
                    lines.append(f"  {modules[m].relative_to(ROOT)}:{line} imports {t}")
    assert not cycles, "import cycles:\n" + "\n".join(
        [" <-> ".join(c) for c in cycles] + lines)


def test_the_checker_sees_function_local_and_relative_imports(tmp_path):
    """The reader itself: a local relative import and a ``from pkg import submodule``."""
    pkg = tmp_path / "core"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("def f():\n    from . import b\n    from .b import thing\n")
    (pkg / "b.py").write_text("import service.server\n")
    modules = {"core": pkg / "__init__.py", "core.a": pkg / "a.py", "core.b": pkg / "b.py",
               "service.server": tmp_path / "server.py"}
    assert {t for t, _ in imports_of("core.a", pkg / "a.py", modules)} == {"core.b"}
    assert {t for t, _ in imports_of("core.b", pkg / "b.py", modules)} == {"service.server"}
    assert _cycles({"x": {"y"}, "y": {"z"}, "z": {"x"}, "w": {"x"}}) == [["x", "y", "z"]]


def test_one_error_family_per_part_under_the_project_error():
    from characters.errors import CharacterFileError, CharactersError, ExportError, PoseFileError
    from core.errors import CoreError, SketchxError
    from devices.errors import DeviceError
    from recordings.errors import RecordingError
    from service.errors import EndpointError, ProtocolError, ServiceError
    from sketchx.errors import CliError
    for base in (CoreError, DeviceError, RecordingError, CharactersError, ServiceError, CliError):
        assert issubclass(base, SketchxError), base
    for err, base in ((CharacterFileError, CharactersError), (PoseFileError, CharactersError),
                      (ExportError, CharactersError), (ProtocolError, ServiceError),
                      (EndpointError, ServiceError)):
        assert issubclass(err, base), err
    assert str(ProtocolError("header.v", "unsupported")) == "header.v: unsupported"
