"""The package's dependencies run one way: read from the source with ``ast``, every import counts (top-level,
inside a function, under TYPE_CHECKING), and no module imports a higher layer, and no modules import each
other in a cycle.

Layers, bottom to top: the ground floor (errors, flavour, scan, codec, bounded_yaml, version, simulate) < io
(and what reads through it: scan_definition, info) < tf < filters (their framework and kernels < the filter
modules < the registry that lists them < the catalogue) < chain < job < the views of a run (report/, plot/'s
figures) < the library's face (api/, and plot/command.py, which reads through it) < fleets (fleet/: many
recordings through api/'s filter_recording) < the package's root (its public names) < the command line
(cli/, console, __main__). Every module has a layer: one no entry names is the root's.
``pytest tests/test_layering.py`` shows it.
"""

from __future__ import annotations

import ast
from collections.abc import Iterable, Mapping
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "scanbatch"

GROUND = 0
IO = 1
TF = 2
FILTER_FRAMEWORK = 3.0  # base, params, spec, notes, kernels/: what the filters stand on
FILTER = 3.1  # the 15 filter modules
REGISTRY = 3.2  # lists the filters
CATALOG = 3.3  # documents the registered filters
CHAIN = 4
JOB = 5
VIEWS = 6
API = 7
FLEET = 7.5
ROOT = 8
CLI = 9

#: Most specific first.
RANKS: tuple[tuple[str, float], ...] = (
    ("scanbatch.errors", GROUND),
    ("scanbatch.flavour", GROUND),
    ("scanbatch.scan", GROUND),
    ("scanbatch.codec", GROUND),
    ("scanbatch.bounded_yaml", GROUND),
    ("scanbatch.version", GROUND),
    ("scanbatch.simulate", GROUND),
    ("scanbatch.io", IO),
    ("scanbatch.scan_definition", IO),
    ("scanbatch.info", IO),
    ("scanbatch.latching", IO),  # what latched means in each family (reads connection metadata)
    ("scanbatch.convert", IO),  # ROS1 <-> ROS 2 conversion of connections and messages
    ("scanbatch.selection", IO),  # --start/--end, topic patterns, a cut's choices (through convert)
    ("scanbatch.tf", TF),
    ("scanbatch.filters.kernels", FILTER_FRAMEWORK),
    ("scanbatch.filters.base", FILTER_FRAMEWORK),
    ("scanbatch.filters.params", FILTER_FRAMEWORK),
    ("scanbatch.filters.spec", FILTER_FRAMEWORK),
    ("scanbatch.filters.notes", FILTER_FRAMEWORK),
    ("scanbatch.filters.registry", REGISTRY),
    ("scanbatch.filters.catalog", CATALOG),
    ("scanbatch.filters", FILTER),  # the package itself (a docstring) and every filter module
    ("scanbatch.chain", CHAIN),
    ("scanbatch.job", JOB),
    ("scanbatch.report", VIEWS),
    ("scanbatch.plot.command", API),
    ("scanbatch.plot", VIEWS),
    ("scanbatch.api", API),
    ("scanbatch.fleet", FLEET),
    ("scanbatch.cli", CLI),
    ("scanbatch.console", CLI),
    ("scanbatch.__main__", CLI),
    ("scanbatch", ROOT),  # the root itself, and any module no entry above names
)

#: Cycles between modules: none (each family subpackage keeps what its reader, writer and summary share in a leaf
#: module: mcap/chunk.py, rosbag1/chunk.py, rosbag2/sqlite_database.py; io/magic.py the bytes files begin with).
#: A new cycle fails the test.
KNOWN_CYCLES: list[frozenset[str]] = []


def module_files(package: Path = PACKAGE) -> dict[str, Path]:
    """Every module of the package by its dotted name (a package by its own name)."""
    modules = {}
    for path in sorted(package.rglob("*.py")):
        parts = list(path.relative_to(package.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        modules[".".join(parts)] = path
    return modules


def imports_of(name: str, path: Path, modules: Iterable[str]) -> dict[str, set[str]]:
    """The package's modules that ``name`` imports anywhere in its source -> the names it takes from each
    ("*" for a plain ``import``). ``from pkg import sub`` imports the module ``pkg.sub``."""
    known = set(modules)
    found: dict[str, set[str]] = {}
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name in known:
                    found.setdefault(alias.name, set()).add("*")
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join([*package[: len(package) - node.level + 1], *([base] if base else [])])
            for alias in node.names:
                target = f"{base}.{alias.name}" if f"{base}.{alias.name}" in known else base
                if target in known and target != name:
                    found.setdefault(target, set()).add(alias.name)
    return found


def import_graph(package: Path = PACKAGE) -> dict[str, dict[str, set[str]]]:
    modules = module_files(package)
    return {name: imports_of(name, path, modules) for name, path in modules.items()}


def rank(module: str) -> float:
    for prefix, value in RANKS:
        if module == prefix or module.startswith(prefix + "."):
            return value
    raise ValueError(f"{module} is not in scanbatch")


def upward_imports(graph: Mapping[str, Mapping[str, set[str]]]) -> list[str]:
    """``importer -> imported`` for every import of a higher layer."""
    wrong = []
    for importer, targets in sorted(graph.items()):
        low = rank(importer)
        for target in sorted(targets):
            if rank(target) > low:
                wrong.append(f"{importer} -> {target}")
    return wrong


def cycles(graph: Mapping[str, Iterable[str]]) -> list[frozenset[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm, without recursion)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in graph:
                    continue
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[node])
            if low[node] == index[node]:
                component = set()
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.add(member)
                    if member == node:
                        break
                if len(component) > 1:
                    found.append(frozenset(component))
    return found


def test_the_walker_sees_the_imports_that_are_there() -> None:
    graph = import_graph()
    assert "scanbatch.filters.registry" in graph["scanbatch.chain.chain"]  # a top-level import
    assert "scanbatch.filters.speckle" in graph["scanbatch.filters.registry"]  # inside a function
    assert "scanbatch.tf.buffer" in graph["scanbatch.filters.kernels.frame_aware"]  # under TYPE_CHECKING too
    speckle = graph["scanbatch.filters.speckle"]  # `from scanbatch.filters.kernels import libm, pairs`: the modules
    assert {"scanbatch.filters.kernels.libm", "scanbatch.filters.kernels.pairs"} <= set(speckle)
    assert "scanbatch.filters.kernels" not in speckle


def test_no_module_imports_a_higher_layer() -> None:
    assert upward_imports(import_graph()) == []


def outside_imports(path: Path) -> set[str]:
    """The top-level names of the packages from outside scanbatch that ``path`` imports anywhere."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
            names.add(node.module.split(".")[0])
    return names - {"scanbatch"}


def test_filters_and_tf_know_nothing_of_chain_files() -> None:
    graph = import_graph()
    for module, path in module_files().items():
        if module.startswith(("scanbatch.filters", "scanbatch.tf")):
            assert not [t for t in graph[module] if t.startswith(("scanbatch.chain", "scanbatch.bounded_yaml"))]
            assert "yaml" not in outside_imports(path), module
    assert "yaml" in outside_imports(PACKAGE / "chain" / "config.py")  # where chain files are read


def test_no_import_cycle_between_modules() -> None:
    found = cycles({module: set(targets) for module, targets in import_graph().items()})
    assert sorted(map(sorted, found)) == sorted(map(sorted, KNOWN_CYCLES))


def test_the_checks_catch_what_they_look_for() -> None:
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a", "d"}, "d": set()}) == [frozenset("abc")]
    assert cycles({"a": {"b"}, "b": set()}) == []
    graph = {
        "scanbatch.filters.range": {"scanbatch.chain.config": {"ROS1"}, "scanbatch.filters.base": {"ScanFilter"}},
        "scanbatch.io.mcap": {"scanbatch.version": {"__version__"}, "scanbatch.job.job": {"run_job"}},
        "scanbatch.filters.kernels.wirth": {"scanbatch.filters.speckle": {"x"}},
        "scanbatch.report.page": {"scanbatch.api.run": {"*"}},
        "scanbatch.cli.filter": {"scanbatch.api.run": {"*"}, "scanbatch": {"open"}},  # downward: fine
        "scanbatch.newmodule": {"scanbatch.cli": {"*"}},  # unnamed: the root's layer
    }
    assert upward_imports(graph) == [
        "scanbatch.filters.kernels.wirth -> scanbatch.filters.speckle",
        "scanbatch.filters.range -> scanbatch.chain.config",
        "scanbatch.io.mcap -> scanbatch.job.job",
        "scanbatch.newmodule -> scanbatch.cli",
        "scanbatch.report.page -> scanbatch.api.run",
    ]
