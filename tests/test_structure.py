"""The package's structure, read from its source with ast: no import circles among pumasim's
modules, and no module reading another module's private (underscore) names.

The rules, as checked here:

- **Imports**: every ``import`` / ``from ... import`` of a pumasim module counts, at the top
  of a file or inside a function (a function-level import is a circle that is only deferred).
  The graph of those edges has no cycle.
- **Private names of modules**: no module imports ``_name`` from another pumasim module
  (``from .recording import _fmt``) or reads ``mod._name`` of a module it imported
  (``kn._quat``, ``_kernels._quat``). The private *modules* themselves (``_kernels``,
  ``_simkernels``, ``_warm`` ...) may be imported: their names without an underscore are
  what they offer the rest of the package.
- **Private attributes of objects**: whether ``x._name`` reads another module's private
  attribute depends on x's type, which ast does not know. The rule checked: outside
  ``self`` / ``cls``, no module reads an attribute whose name is in :data:`OTHERS_PRIVATE`
  unless it is the module that defines it (the cases that were used across modules:
  ``robot._K``, ``sim._plan``, ``sim._law`` ...). Within one module a class may read its own
  objects' private attributes (``ServoState`` and ``Simulator`` in sim.py).
"""
import ast
import subprocess
import sys
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "src" / "pumasim"
MODULES = {p.stem: p for p in sorted(PKG.glob("*.py"))}

# private attributes that another module once read, mapped to the module that owns them
OTHERS_PRIVATE = {
    "_K": "robot", "_Kf": "robot", "_ep": "robot", "_base": "robot", "_user_robots": "robot",
    "_plan": "sim", "_law": "sim", "_physics": "sim", "_work": "sim", "_mode_t0": "sim",
    "_user_data": "sim", "_fmt": "recording", "_quat": "_kernels", "_tb": "trajectory",
    "_T": "trajectory",
}


def _tree(name):
    return ast.parse(MODULES[name].read_text(encoding="utf-8"), filename=str(MODULES[name]))


def _target(node, name):
    """The pumasim modules an import node refers to (``__init__`` for the package)."""
    out = []
    if isinstance(node, ast.ImportFrom):
        if node.level == 1 or (node.level == 0 and (node.module or "").split(".")[0] ==
                               "pumasim"):
            parts = (node.module or "").split(".")
            if node.level == 0:
                parts = parts[1:]
            if parts and parts[0]:
                out.append(parts[0])
            else:                         # from . import x, y: modules or the package's names
                for a in node.names:
                    out.append(a.name if a.name in MODULES else "__init__")
    elif isinstance(node, ast.Import):
        for a in node.names:
            parts = a.name.split(".")
            if parts[0] == "pumasim":
                out.append(parts[1] if len(parts) > 1 else "__init__")
    return [m for m in out if m in MODULES and m != name]


def import_graph():
    """{module: set of pumasim modules it imports (anywhere in the file)}."""
    graph = {}
    for name in MODULES:
        deps = set()
        for node in ast.walk(_tree(name)):
            deps.update(_target(node, name))
        graph[name] = deps
    return graph


def find_cycle(graph):
    """One import cycle as a list of modules (first == last), or None."""
    state, stack = {}, []

    def visit(m):
        state[m] = 1
        stack.append(m)
        for d in sorted(graph[m]):
            if state.get(d) == 1:
                return stack[stack.index(d):] + [d]
            if d not in state:
                c = visit(d)
                if c:
                    return c
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state:
            c = visit(m)
            if c:
                return c
    return None


def test_the_cycle_finder_finds_a_cycle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set(), "c": {"a", "b"}}) is None


def test_no_import_cycle_among_the_package_modules():
    graph = import_graph()
    assert graph["robot"] >= {"checks", "ik"} and "checks" in graph["ik"]   # the graph is read
    cycle = find_cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


@pytest.mark.parametrize("name", sorted(m for m in MODULES if m != "__init__"))
def test_each_module_imports_alone(name):
    """Each module imported first, alone, in a fresh interpreter (an import circle that
    depends on the import order fails here)."""
    p = subprocess.run([sys.executable, "-c", f"import pumasim.{name}"], capture_output=True,
                       text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]


def _private_uses(name, source=None):
    """(line, text) of every read of another module's private name in module ``name`` (its
    file, or ``source``)."""
    tree = _tree(name) if source is None else ast.parse(source)
    module_aliases = {}                   # local name -> pumasim module
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            targets = _target(node, name)
            for a in node.names:
                local = a.asname or a.name
                if a.name in MODULES:     # from . import _kernels as kn
                    module_aliases[local] = a.name
                elif a.name.startswith("_") and not a.name.startswith("__") and targets:
                    found.append((node.lineno, f"from {targets[0]} import {a.name}"))
        elif isinstance(node, ast.Import):
            for a in node.names:
                parts = a.name.split(".")
                if parts[0] == "pumasim" and len(parts) > 1 and a.asname:
                    module_aliases[a.asname] = parts[1]
    for node in ast.walk(tree):
        if not isinstance(node, ast.Attribute) or not node.attr.startswith("_") or \
                node.attr.startswith("__"):
            continue
        v = node.value
        if isinstance(v, ast.Name) and v.id in module_aliases and \
                module_aliases[v.id] != name:
            found.append((node.lineno, f"{v.id}.{node.attr} ({module_aliases[v.id]})"))
        elif node.attr in OTHERS_PRIVATE and OTHERS_PRIVATE[node.attr] != name and not (
                isinstance(v, ast.Name) and v.id in ("self", "cls")):
            found.append((node.lineno, ast.unparse(node)))
    return sorted(found)


def test_the_private_name_check_sees_a_use():
    import textwrap
    src = textwrap.dedent("""
        from . import _kernels as kn
        from .recording import _fmt, check_writable
        def f(sim, r):
            return kn._quat, sim._plan, r._K, self_._x
    """)
    uses = [t for _, t in _private_uses("probe", src)]
    assert "from recording import _fmt" in uses and "kn._quat (_kernels)" in uses
    assert "sim._plan" in uses and "r._K" in uses and not any("_x" in u for u in uses)


@pytest.mark.parametrize("name", sorted(m for m in MODULES if m not in ("_kernels",
                                                                        "_simkernels")))
def test_no_module_reads_another_modules_private_names(name):
    uses = _private_uses(name)
    assert not uses, f"{name}.py reads private names of other modules: {uses}"


def test_matrix_to_quaternion_equals_the_kernels():
    """The viewer's frame quaternions (orientation.matrix_to_quaternion) are the kernels'
    (_kernels._quat, which the viewer called before): the same arithmetic, bit for bit."""
    import numpy as np

    import pumasim
    from pumasim import _kernels as kn
    from pumasim import orientation as ori
    r = pumasim.robot("puma560")
    q = np.random.default_rng(3).uniform(-3, 3, (40, 6))
    R = np.ascontiguousarray(r.joint_frames(q)[..., :3, :3]).reshape(-1, 3, 3)
    R = np.concatenate([R, np.diag([1.0, -1, -1])[None], np.diag([-1.0, 1, -1])[None],
                        np.diag([-1.0, -1, 1])[None], np.eye(3)[None]])
    want = np.array([kn._quat(R, i) for i in range(len(R))])
    assert np.array_equal(ori.matrix_to_quaternion(R), want)
    assert ori.matrix_to_quaternion(R.reshape(2, -1, 3, 3)).shape == (2, len(R) // 2, 4)


SHIPPED = {"puma560", "puma1", "puma3", "puma4", "rrr"}


@pytest.mark.parametrize("name", ["robot", "ik", "recording", "sim"])
def test_no_special_case_by_robot_name(name):
    """What differs between robots is a field of the model file (x_names, ik), not a
    comparison of the robot's name with a shipped one (``name in ("puma3", "rrr")``). The
    gather reader's column-count table (recording.py) is the one case left: it maps the
    original's files to robots, see there."""
    def is_name(e):                       # robot.name, self.name, name
        return (isinstance(e, ast.Attribute) and e.attr == "name") or \
            (isinstance(e, ast.Name) and e.id == "name")

    found = []
    for node in ast.walk(_tree(name)):
        if isinstance(node, ast.Compare):
            sides = [node.left, *node.comparators]
            consts = [c for e in sides for c in ast.walk(e)
                      if isinstance(c, ast.Constant) and c.value in SHIPPED]
            if consts and any(is_name(e) for e in sides):
                found.append((node.lineno, ast.unparse(node)))
    assert not found, found


def test_first_call_safe_wraps_only_the_first_call(monkeypatch):
    """The kernels Python calls directly get their first call (the compile or cache load)
    under interrupts_when_safe, and later calls go straight through."""
    from pumasim import _signals
    entered = []

    class Spy:
        def __enter__(self):
            entered.append(1)

        def __exit__(self, *exc):
            return False
    monkeypatch.setattr(_signals, "interrupts_when_safe", Spy)
    calls = []

    def kernel(a, b):
        calls.append((a, b))
        return a + b
    assert _signals.first_call_safe(kernel, 1, 2) == 3
    assert _signals.first_call_safe(kernel, 3, 4) == 7
    assert calls == [(1, 2), (3, 4)] and entered == [1]
