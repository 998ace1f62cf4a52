"""The project's module structure: no import cycle, no module over 500 lines.

The import graph is read with :mod:`ast` (nothing is imported): every
``import`` and ``from ... import`` of a project module (``clothgrasp_ros.*``,
``msg_adapters.*``), at module level and inside functions, relative imports
resolved.  ``from package import name`` is an edge to ``package.name`` when
that is a module, else to the package itself.  Both checks run per package so
that the report names the package at fault.
"""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TOP_PACKAGES = ("clothgrasp_ros", "msg_adapters")
MAX_LINES = 500


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def project_modules() -> dict:
    """Dotted name -> path of every module of the top packages."""
    out = {}
    for top in TOP_PACKAGES:
        for path in sorted((ROOT / top).rglob("*.py")):
            out[_module_name(path)] = path
    return out


def _resolve(module: str, is_package: bool, level: int, target) -> str:
    """The absolute name of ``from <level dots><target> import ...`` written in ``module``."""
    if level == 0:
        return target or ""
    base = module.split(".")
    if not is_package:
        base = base[:-1]
    if level > 1:
        base = base[: -(level - 1)]
    return ".".join(base + ([target] if target else []))


def imports_of(module: str, path: Path, modules) -> set:
    """Project modules that ``module`` imports, anywhere in its file."""
    is_package = path.name == "__init__.py"
    found = set()

    def add(name):
        # the longest project module that is the name or a package above it
        while name and name not in modules:
            name = name.rpartition(".")[0]
        if name and name != module:
            found.add(name)

    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                add(alias.name)
        elif isinstance(node, ast.ImportFrom):
            base = _resolve(module, is_package, node.level, node.module)
            for alias in node.names:
                sub = f"{base}.{alias.name}" if base else alias.name
                add(sub if sub in modules else base)
    return found


def import_graph() -> dict:
    modules = project_modules()
    return {name: imports_of(name, path, modules) for name, path in modules.items()}


def cycles(graph: dict) -> list:
    """The strongly connected components of more than one module (Tarjan), each as a list of names."""
    index, low, stack, on_stack, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def a_cycle(graph: dict, component) -> list:
    """One closed path inside ``component``: [a, b, ..., a] (every module of a component has an edge into it)."""
    comp = set(component)
    path = [min(comp)]
    while True:
        nxt = min(w for w in graph[path[-1]] if w in comp)
        if nxt in path:
            return path[path.index(nxt) :] + [nxt]
        path.append(nxt)


def _package_of(module: str) -> str:
    parts = module.split(".")
    return (
        ".".join(parts[:2])
        if len(parts) > 1 and (ROOT / parts[0] / parts[1]).is_dir()
        else parts[0]
    )


def packages() -> list:
    return sorted({_package_of(m) for m in project_modules()})


def test_import_graph_is_read():
    graph = import_graph()
    # a few edges that must be seen: relative, function-level, from-package-import-module
    assert "clothgrasp_ros.nodes.common" in graph["clothgrasp_ros.nodes.keypart_node"]
    assert "msg_adapters" in graph["clothgrasp_ros.nodes.keypart_node"]
    assert "clothgrasp_ros.perception.labels" in graph["clothgrasp_ros.nodes.keypart_node"]
    assert (
        "clothgrasp_ros.perception.keypart.detector" in graph["clothgrasp_ros.nodes.keypart_node"]
    )
    assert "clothgrasp_ros.io.dataset" in graph["clothgrasp_ros.synth.generator"]  # in a function
    assert "clothgrasp_ros.types" in graph["msg_adapters.pointcloud2"]


def test_cycle_finder_finds_cycles():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a", "d"}, "d": set(), "e": {"e"}}
    (comp,) = cycles(graph)
    assert comp == ["a", "b", "c"]
    assert a_cycle(graph, comp) == ["a", "b", "c", "a"]


@pytest.mark.parametrize("package", packages())
def test_no_import_cycle(package):
    graph = import_graph()
    bad = [c for c in cycles(graph) if any(_package_of(m) == package for m in c)]
    assert not bad, (
        "import cycles through "
        + package
        + ":\n"
        + "\n".join(
            " -> ".join(a_cycle(graph, c)) + f"  ({len(c)} modules in the cycle's component)"
            for c in bad
        )
    )


def _source_files():
    """Every .py file of the repository outside test/ (and hidden folders)."""
    for path in sorted(ROOT.rglob("*.py")):
        rel = path.relative_to(ROOT)
        if rel.parts[0] == "test" or any(p.startswith(".") for p in rel.parts):
            continue
        yield rel


def _group(rel: Path) -> str:
    return _package_of(_module_name(ROOT / rel)) if rel.parts[0] in TOP_PACKAGES else rel.parts[0]


@pytest.mark.parametrize("group", sorted({_group(r) for r in _source_files()}))
def test_no_module_over_500_lines(group):
    long = {
        str(r): n
        for r in _source_files()
        if _group(r) == group
        for n in [len((ROOT / r).read_text().splitlines())]
        if n > MAX_LINES
    }
    assert not long, f"modules over {MAX_LINES} lines: {long}"


def test_names_module_is_a_leaf():
    """nodes/names.py is pure data: setup.py runs it by path before the package is installed."""
    import runpy

    path = ROOT / "clothgrasp_ros" / "nodes" / "names.py"
    tree = ast.parse(path.read_text())
    assert not [n for n in ast.walk(tree) if isinstance(n, (ast.Import, ast.ImportFrom))]
    names = runpy.run_path(str(path))
    assert names["NODE_NAMES"] == ("replay_node", "keypart_node", "wrinkle_node", "grasp_node")
    assert "clothgrasp_bringup = clothgrasp_ros.nodes.bringup:main" in names["console_scripts"]()
