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


# -------------------------------------------------------------------------- layers
#: What each layer may import of the others (besides itself): the data flows one way, io and
#: perception never import nodes, perception never imports io, nodes and commands sit on top.
LAYERS = {
    "clothgrasp_ros.types": set(),
    "clothgrasp_ros.data": set(),  # the bundled model's folder
    "msg_adapters": {"clothgrasp_ros.types"},
    "clothgrasp_ros.perception": {"clothgrasp_ros.types"},
    "clothgrasp_ros.io": {"clothgrasp_ros.types", "msg_adapters"},
    "clothgrasp_ros": {"clothgrasp_ros.types", "clothgrasp_ros.io"},  # the package's __init__
    "clothgrasp_ros.synth": {
        "clothgrasp_ros.types",
        "clothgrasp_ros.io",
        "clothgrasp_ros.perception",
    },
    "clothgrasp_ros.evaluation": {
        "clothgrasp_ros.types",
        "clothgrasp_ros.io",
        "clothgrasp_ros.perception",
    },
    "clothgrasp_ros.annotate": {
        "clothgrasp_ros",
        "clothgrasp_ros.types",
        "clothgrasp_ros.io",
        "clothgrasp_ros.perception",
        "clothgrasp_ros.evaluation",
    },
    "clothgrasp_ros.nodes": {
        "clothgrasp_ros.types",
        "clothgrasp_ros.io",
        "clothgrasp_ros.perception",
        "msg_adapters",
    },
    "clothgrasp_ros.benchmark": {
        "clothgrasp_ros.types",
        "clothgrasp_ros.io",
        "clothgrasp_ros.perception",
        "clothgrasp_ros.synth",
        "clothgrasp_ros.nodes",
        "msg_adapters",
    },
    "clothgrasp_ros.commands": {
        "clothgrasp_ros",
        "clothgrasp_ros.types",
        "clothgrasp_ros.io",
        "clothgrasp_ros.perception",
        "clothgrasp_ros.synth",
        "clothgrasp_ros.evaluation",
        "clothgrasp_ros.annotate",
        "clothgrasp_ros.benchmark",
        "clothgrasp_ros.nodes",
        "msg_adapters",
    },
    "clothgrasp_ros.cli": {"clothgrasp_ros"},  # the verbs' modules by name, at run time
}


def _layer(module: str) -> str:
    if module.startswith("msg_adapters"):
        return "msg_adapters"
    parts = module.split(".")
    return ".".join(parts[:2]) if len(parts) > 1 else parts[0]


def layer_violations(graph) -> list:
    """``(module, imported)`` pairs that cross layers the wrong way (:data:`LAYERS`)."""
    bad = []
    for mod, deps in sorted(graph.items()):
        a = _layer(mod)
        for dep in sorted(deps):
            b = _layer(dep)
            if b != a and b not in LAYERS.get(a, set()):
                bad.append((mod, dep))
    return bad


def test_every_layer_is_listed():
    assert {_layer(m) for m in project_modules()} <= set(LAYERS)


def test_layer_checker_finds_a_wrong_way_import():
    graph = {
        "clothgrasp_ros.perception.pipeline": {"clothgrasp_ros.io.dataset"},
        "clothgrasp_ros.io.bag": {"clothgrasp_ros.nodes.names", "clothgrasp_ros.types"},
        "clothgrasp_ros.nodes.keypart_node": {"clothgrasp_ros.perception.pipeline"},
    }
    assert layer_violations(graph) == [
        ("clothgrasp_ros.io.bag", "clothgrasp_ros.nodes.names"),
        ("clothgrasp_ros.perception.pipeline", "clothgrasp_ros.io.dataset"),
    ]


def test_layers_are_kept():
    bad = layer_violations(import_graph())
    assert not bad, "imports across layers the wrong way:\n" + "\n".join(
        f"{a} imports {b}" for a, b in bad
    )


def test_bag_reader_default_topic_is_the_nodes_cloud_topic():
    from clothgrasp_ros.io.bag import DEFAULT_CLOUD_TOPIC
    from clothgrasp_ros.nodes.names import CLOUD_TOPIC

    assert DEFAULT_CLOUD_TOPIC == CLOUD_TOPIC


# ----------------------------------------------------------- function-local imports


def unexplained_local_imports(path: Path) -> list:
    """Line numbers of imports inside functions whose block has no comment line right above."""
    lines = path.read_text().splitlines()
    out = []
    for fn in ast.walk(ast.parse("\n".join(lines))):
        if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
            continue
        for node in ast.walk(fn):
            if not isinstance(node, (ast.Import, ast.ImportFrom)):
                continue
            i = node.lineno - 2  # the line above, 0-based
            # a block of imports shares the comment above its first line
            while i >= 0 and (
                lines[i].strip().startswith(("import ", "from "))
                or lines[i].strip() in ("", ")")
                or lines[i].startswith(" " * (node.col_offset + 4))
            ):
                i -= 1
            if i < 0 or not lines[i].strip().startswith("#"):
                out.append(node.lineno)
    return sorted(set(out))


def test_local_import_checker():
    src = (
        "def f():\n    # reason\n    import a\n    from b import (\n        c,\n    )\n"
        "\n    import d\n\n\ndef g():\n    x = 1\n    import e\n"
    )
    p = Path(__file__).parent / "_structure_probe.tmp"
    try:
        p.write_text(src)
        assert unexplained_local_imports(p) == [13]
    finally:
        p.unlink()


def test_function_local_imports_say_why():
    """Imports inside functions only for heavy or optional packages, each with its reason."""
    bad = {}
    for rel in _source_files():
        if rel.parts[0] not in TOP_PACKAGES:
            continue
        lines = unexplained_local_imports(ROOT / rel)
        if lines:
            bad[str(rel)] = lines
    assert not bad, f"function-local imports without a reason comment: {bad}"
