"""No production code that only tests call (issue 25, item 4).

Every public function and class at the top of a module of the parts (``core``, ``devices``,
``recordings``, ``characters``, ``service``, ``sketchx``), and every public method of a class
there, must have a caller in the parts themselves -- not only in ``tests/`` or
``benchmarks/``. Read with ``ast``:

- a top-level name is used where another module imports it (directly or through a package
  that re-exports it) and names it, or reads it as ``module.name``; where its own module names
  it outside its own body; or where ``pyproject.toml`` names it (``module:Name`` entry points);
- a method is used where any attribute of that name is read outside the method's own body
  (by name only, so a method sharing its name with a used one passes: the scan can miss dead
  methods, never flag a used one).

What the parts call without naming it (a protocol, a framework's callback, a table of names)
or what is kept for a reason stands in :data:`ALLOWED`, each with its reason.
"""
from __future__ import annotations

import ast
import functools
import re
from pathlib import Path

from tests.test_architecture import ROOT, _is_package, _modules

#: (module, name) -> why it stays without a production caller. ``name`` is ``Class.method``
#: for a method; ``module`` may end in ``.*`` (every module of a package).
ALLOWED = {
    # called by name or by a framework, never named by our code
    ("sketchx.commands.*", "add_arguments"): "the command interface: sketchx.cli imports the command's module and calls it",
    ("sketchx.commands.*", "run"): "the command interface: sketchx.cli imports the command's module and calls it",
    ("core.history", "History.undo"): "called by the command's name: getattr(history, event.command) in PosingSession.apply",
    ("core.history", "History.redo"): "called by the command's name: getattr(history, event.command) in PosingSession.apply",
    ("service.curve", "_AuthorisedKeys.callback"): "pyzmq's authenticator calls it for each CURVE client key",
    ("devices.hid.vendors.*", "for_capture"): "a vendor protocol module's interface: devices.hid.vendors calls "
                                              "it on each module of its table",
    ("devices.hid.vendors.*", "for_device"): "a vendor protocol module's interface: devices.hid.vendors calls "
                                             "it on the family's module",
    ("service.bridges.blender.sketchx_live", "register"): "Blender calls it when the add-on is enabled",
    ("service.bridges.blender.sketchx_live", "unregister"): "Blender calls it when the add-on is disabled",
    ("service.bridges.blender.sketchx_live", "SKETCHX_OT_connect.execute"): "Blender runs an operator's execute",
    ("service.bridges.blender.sketchx_live", "SKETCHX_OT_disconnect.execute"): "Blender runs an operator's execute",
    ("service.bridges.blender.sketchx_live", "SKETCHX_OT_record.execute"): "Blender runs an operator's execute",
    ("service.bridges.blender.sketchx_live", "SKETCHX_OT_bake.execute"): "Blender runs an operator's execute",
    ("service.bridges.blender.sketchx_live", "SKETCHX_OT_install_dependencies.execute"):
        "Blender runs an operator's execute",
    ("service.bridges.blender.sketchx_live", "SKETCHX_PT_live.draw"): "Blender draws a panel with it",
    ("service.web.guard", "_Guarded.connection_made"): "asyncio calls a protocol's callbacks",
    ("service.web.guard", "_Guarded.connection_lost"): "asyncio calls a protocol's callbacks",
    ("service.web.guard", "_Guarded.data_received"): "asyncio calls a protocol's callbacks",
    ("service.web.guard", "_Guarded.eof_received"): "asyncio calls a protocol's callbacks",
    ("service.web.guard", "_Guarded.pause_writing"): "asyncio calls a protocol's callbacks",
    ("service.web.guard", "_Guarded.resume_writing"): "asyncio calls a protocol's callbacks",
    # public, for users' scripts (the tests use them as a user would)
    ("service.client", "LocalServer"): "a `sketchx serve` child process on free ports, for scripts; the tests "
                                        "and benchmarks start their servers with it",
    ("service.client", "Client.load_character"): "the client call of the server's load_character command "
                                                 "(docs/protocol.md); revisit after merge (issue 23)",
    ("characters.gltf_import", "read_joint_tracks"): "the reader of the animation tracks characters.gltf_export "
                                                     "writes, beside it (house rule 6: round-trip tested)",
    # every rule of core.reference: the readable numpy form the compiled kernels are held to
    ("core.reference.*", "*"): "the readable reference each kernel branch is held to (tests/core/test_*_kernels.py)",
    ("core.nurbs", "EPCurve.control_points"): "the curve's NURBS form (docs/method.md), what another tool needs",
    ("core.nurbs", "EPCurve.knots"): "the curve's NURBS form (docs/method.md), Maya's knot convention",
    ("core.nurbs", "EPCurve.full_knots"): "the curve's NURBS form (docs/method.md), glTF/OpenNURBS's knot vector",
    ("core.posing", "PosingSession.region_surface"): "the session's read accessors (beside curve(), displacement())",
    # readable references the tests hold the fast paths to (issue 25, item 2)
    ("core.skinning", "skin_matrices"): "general LBS by world-from-rest matrices: the reference skin() is held "
                                        "to, the form the studio page's skinMatrices computes",
    ("core.skinning", "pose_matrices"): "a pose's world-from-rest matrices, the reference of skin() and the page",
    ("core.camera", "look_at"): "the camera a client sends: the page's math3d.js lookAt is held to it "
                                "(tests/web/test_page_rules.py), the tests' cameras",
    ("core.camera", "perspective"): "the projection a client sends: the page's math3d.js perspective is held "
                                    "to it (tests/web/test_page_rules.py), the tests' cameras",
    # being changed by another issue: revisit after merge
    ("service.bridges.vmc", "from_unity"): "revisit after merge: the bridges are being changed (issue 22)",
    ("characters.gltf_export", "export_positions"): "a skinned glb of joint positions without curves (build + "
                                                   "atomic write), for scripts; sketchx export adds the curves "
                                                   "(gltf_curves.export_with_curves)",
    ("characters.gltf_curves", "read_curves_csv"): "the reader of the curves CSV the export writes, beside its "
                                                  "writer (house rule 6: round-trip tested)",
    ("core.blendshapes", "BlendRig.curves_numpy"): "the readable numpy reference the compiled curves are held to",
    ("characters.expressions", "expression_range"): "the range gauge (mm per expression at an adult's size) of "
                                                    "benchmarks/bench_deformation.py and the gesture tests",
    ("characters.default_head.weights", "falloff_weights"): "benchmarks/bench_deformation.py's side-by-side with "
                                                            "version 1's weights; revisit after merge (issue 24)",
}

#: Method names the language or a library calls (never named by our code).
PROTOCOL = re.compile(r"__\w+__")


def _package_of(module: str, path: Path) -> str:
    return module if _is_package(path) else module.rpartition(".")[0]


def _origin_module(node: ast.ImportFrom, package: str) -> str:
    if not node.level:
        return node.module or ""
    base = package.split(".")
    base = base[:len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


class _Module:
    """One module's tree: what it defines at the top, and what its import names stand for."""

    def __init__(self, name: str, path: Path, modules: dict):
        self.name = name
        self.tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        self.defs = {n.name: n for n in self.tree.body
                     if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef))}
        self.module_alias = {}      # local name -> a project module
        self.name_alias = {}        # local name -> (project module, name in it)
        package = _package_of(name, path)
        for node in ast.walk(self.tree):
            if isinstance(node, ast.Import):
                for a in node.names:
                    if a.name in modules:
                        self.module_alias[a.asname or a.name.split(".")[0]] = a.name if a.asname else a.name.split(".")[0]
            elif isinstance(node, ast.ImportFrom):
                origin = _origin_module(node, package)
                for a in node.names:
                    local = a.asname or a.name
                    if f"{origin}.{a.name}" in modules:
                        self.module_alias[local] = f"{origin}.{a.name}"
                    elif origin in modules:
                        self.name_alias[local] = (origin, a.name)


def _scan():
    modules = _modules()
    trees = {m: _Module(m, p, modules) for m, p in modules.items()}

    def origin(module, name, seen=()):
        """Where ``module.name`` is defined (following re-exports)."""
        t = trees.get(module)
        if t is None or name in t.defs or (module, name) in seen:
            return module, name
        if name in t.name_alias:
            return origin(*t.name_alias[name], seen + ((module, name),))
        return module, name

    used, attrs = set(), {}        # (module, name) used; attribute name -> lines outside whose body
    for m, t in trees.items():
        owner = {}                 # id(node) -> the top-level def (or Class.method) it lies in
        for d in t.defs.values():
            for sub in ast.walk(d):
                owner[id(sub)] = d.name
            if isinstance(d, ast.ClassDef):
                for meth in d.body:
                    if isinstance(meth, (ast.FunctionDef, ast.AsyncFunctionDef)):
                        for sub in ast.walk(meth):
                            owner[id(sub)] = f"{d.name}.{meth.name}"
        for node in ast.walk(t.tree):
            inside = owner.get(id(node))
            if isinstance(node, ast.Name):
                if node.id in t.name_alias:
                    used.add(origin(*t.name_alias[node.id]))
                elif node.id in t.defs and inside != node.id:
                    used.add((m, node.id))
            elif isinstance(node, ast.Attribute):
                if isinstance(node.value, ast.Name) and node.value.id in t.module_alias:
                    used.add(origin(t.module_alias[node.value.id], node.attr))
                attrs.setdefault(node.attr, set()).add((m, inside))
    for entry in re.findall(r'"([\w.]+):(\w+)"', (ROOT / "pyproject.toml").read_text()):
        used.add(origin(*entry))
    return trees, used, attrs


def _allowed(module: str, name: str) -> bool:
    return any((name == n or n == "*") and (module == m or m.endswith(".*") and module.startswith(m[:-1]))
               for m, n in ALLOWED)


@functools.lru_cache(maxsize=1)
def _without_caller() -> tuple:
    """(module, name) of every public function, class and method no production code calls
    (``name`` is ``Class.method`` for a method)."""
    trees, used, attrs = _scan()
    out = []
    for m, t in trees.items():
        for name, d in t.defs.items():
            if not name.startswith("_") and (m, name) not in used:
                out.append((m, name))
            if not isinstance(d, ast.ClassDef):
                continue
            for meth in d.body:                          # its public methods (of a private class too)
                if not isinstance(meth, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    continue
                q = f"{name}.{meth.name}"
                if meth.name.startswith("_") or PROTOCOL.fullmatch(meth.name):
                    continue
                if not any(i != q for _, i in attrs.get(meth.name, ())):
                    out.append((m, q))
    return tuple(out)


def test_every_public_function_and_class_has_a_production_caller():
    unused = sorted(f"{m}.{n}" for m, n in _without_caller() if not _allowed(m, n))
    assert not unused, ("public code no production module calls (delete it, use it, or allow it "
                        "with a reason in ALLOWED):\n  " + "\n  ".join(unused))


def test_every_allowance_is_still_needed():
    """An allowance for a name that is gone, or that now has a production caller, is stale."""
    unused = _without_caller()
    stale = [f"{m}.{n}" for m, n in ALLOWED
             if not any((name == n or n == "*") and (mod == m or m.endswith(".*") and mod.startswith(m[:-1]))
                        for mod, name in unused)]
    assert not stale, "ALLOWED names code that is gone or now has a caller: " + ", ".join(stale)
