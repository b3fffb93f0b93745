"""The layout keeps its shape: layers point down, no import cycles, no private reaches, small units.

An AST scan of every module of the package (and of the benchmarks and examples, for private
reaches), with imports inside functions counted. What it enforces is documented in
docs/architecture.md.
"""

from __future__ import annotations

import ast
import fnmatch
import tomllib
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]
PACKAGE = ROOT / "optarm"

# Layers from the bottom; a module may import modules of its own unit (its top-level module
# or subpackage) or of a strictly lower layer.
LAYERS = [
    ["optarm.errors", "optarm.status"],
    ["optarm._validate"],
    ["optarm.rotations"],
    ["optarm.symbolic"],
    ["optarm.compile"],
    ["optarm.robot"],
    ["optarm.collision"],
    ["optarm.ik", "optarm.simulate", "optarm.codegen"],
    ["optarm.trajectory"],
    ["optarm.plots", "optarm.viz", "optarm._meshcat_server"],
    ["optarm.experiments", "optarm.peers", "optarm.benchmark"],
    ["optarm.study"],
    ["optarm.cli"],
    ["optarm.__main__"],
]
RANK = {unit: rank for rank, units in enumerate(LAYERS) for unit in units}

# Optional dependencies (extras): imported inside the functions that need them, never at the
# top of a module, so that `import optarm` works without them.
OPTIONAL = {"meshcat", "matplotlib", "umsgpack", "zmq", "tornado", "trac_ik", "pink",
            "qpsolvers", "roboticstoolbox", "dask", "ruckig", "scipy", "xacro", "eaik", "daqp"}

MAX_MODULE_LINES = 400
MAX_FUNCTION_LINES = 80   # the body, docstring aside
MAX_CLASS_LINES = 300


@dataclass(frozen=True)
class Import:
    module: str           # the importing module
    target: str           # the optarm module (or external top-level package) imported
    names: tuple[str, ...]  # names taken with `from target import ...`
    line: int
    in_function: bool
    type_checking: bool


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


MODULES = modules()


def is_package(name: str) -> bool:
    return (ROOT / Path(*name.split(".")) / "__init__.py").exists()


def resolve(module: str, node: ast.ImportFrom) -> str:
    if node.level == 0:
        return node.module or ""
    base = module.split(".")
    if not is_package(module):
        base = base[:-1]
    base = base[:len(base) - node.level + 1]
    return ".".join(base + ([node.module] if node.module else []))


def unit(name: str) -> str:
    parts = name.split(".")
    return ".".join(parts[:2]) if len(parts) > 1 else name


class Scanner(ast.NodeVisitor):
    def __init__(self, module: str):
        self.module = module
        self.imports: list[Import] = []
        self.depth = 0
        self.type_checking = 0

    def visit_FunctionDef(self, node):  # noqa: N802
        self.depth += 1
        self.generic_visit(node)
        self.depth -= 1

    visit_AsyncFunctionDef = visit_FunctionDef

    def visit_If(self, node):  # noqa: N802
        guarded = isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING"
        self.type_checking += guarded
        for child in node.body:
            self.visit(child)
        self.type_checking -= guarded
        for child in node.orelse:
            self.visit(child)

    def _add(self, target: str, names: tuple[str, ...], line: int) -> None:
        self.imports.append(Import(self.module, target, names, line, self.depth > 0,
                                   self.type_checking > 0))

    def visit_Import(self, node):  # noqa: N802
        for alias in node.names:
            self._add(alias.name, (), node.lineno)

    def visit_ImportFrom(self, node):  # noqa: N802
        target = resolve(self.module, node)
        names = tuple(a.name for a in node.names)
        submodules = [n for n in names if f"{target}.{n}" in MODULES]
        for n in submodules:
            self._add(f"{target}.{n}", (), node.lineno)
        rest = tuple(n for n in names if n not in submodules)
        if rest or not submodules:
            self._add(target, rest, node.lineno)


def scan(name: str, path: Path) -> tuple[ast.Module, list[Import]]:
    tree = ast.parse(path.read_text(), filename=str(path))
    scanner = Scanner(name)
    scanner.visit(tree)
    return tree, scanner.imports


SCANS = {name: scan(name, path) for name, path in MODULES.items()}


def edges(type_checking: bool = False) -> dict[str, set[str]]:
    """Import edges among optarm's modules (TYPE_CHECKING imports only with `type_checking`;
    never a package's __init__ importing its own descendants, which is re-exporting)."""
    graph: dict[str, set[str]] = {name: set() for name in MODULES}
    for name, (_, imports) in SCANS.items():
        for imp in imports:
            if imp.type_checking and not type_checking:
                continue
            if imp.target not in MODULES or imp.target == name:
                continue
            if is_package(name) and imp.target.startswith(name + "."):
                continue
            graph[name].add(imp.target)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_scanner_sees_function_level_imports_and_cycles():
    source = "import os\n\ndef f():\n    from optarm import ik\n    import json\n"
    scanner = Scanner("optarm.example")
    scanner.visit(ast.parse(source))
    assert [(i.target, i.in_function) for i in scanner.imports] == [
        ("os", False), ("optarm.ik", True), ("json", True)]
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycles_with_function_level_imports_counted():
    assert cycles(edges()) == []


def test_no_import_cycles_even_through_type_checking_imports():
    # a type named only for hints still ties two modules: each would need the other to be read
    assert cycles(edges(type_checking=True)) == []


def test_every_module_belongs_to_a_layer():
    missing = sorted({unit(name) for name in MODULES} - set(RANK) - {"optarm"})
    assert missing == [], f"add {missing} to LAYERS (and docs/architecture.md)"


def test_layers_point_down():
    wrong = []
    for name, targets in edges().items():
        if name == "optarm":  # the package re-exports the public API
            continue
        for target in targets:
            a, b = unit(name), unit(target)
            if a != b and not RANK[b] < RANK[a]:
                wrong.append(f"{name} imports {target} (layer {RANK[b]} >= {RANK[a]})")
    assert wrong == []


def test_function_level_imports_only_for_optional_dependencies():
    wrong = [f"{imp.module}:{imp.line} imports {imp.target} inside a function"
             for _, imports in SCANS.values() for imp in imports
             if imp.in_function and imp.target.split(".")[0] not in OPTIONAL]
    assert wrong == []


def test_optional_dependencies_are_not_imported_at_module_level():
    wrong = [f"{imp.module}:{imp.line} imports {imp.target} at module level"
             for _, imports in SCANS.values() for imp in imports
             if not imp.in_function and not imp.type_checking
             and imp.target.split(".")[0] in OPTIONAL]
    assert wrong == []


def private_reaches(name: str, tree: ast.Module, imports: list[Import]) -> list[str]:
    """Underscore names of another module used here: imported, or read as an attribute of
    anything but self/cls; and private modules of another package imported."""
    out = []
    own_package = name if name in MODULES and is_package(name) else name.rpartition(".")[0]
    for imp in imports:
        private_module = [p for p in imp.target.split(".") if p.startswith("_")
                          and not p.startswith("__")]
        if private_module and imp.target.startswith("optarm"):
            owner = imp.target.rpartition(".")[0]
            if not (own_package + ".").startswith(owner + "."):
                out.append(f"{name}:{imp.line} imports the private module {imp.target}")
        for n in imp.names:
            if n.startswith("_") and not n.startswith("__"):
                out.append(f"{name}:{imp.line} imports {n} from {imp.target}")
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and node.attr.startswith("_")
                and not node.attr.startswith("__")
                and not (isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"))):
            out.append(f"{name}:{node.lineno} reads .{node.attr}")
    return out


def test_the_private_reach_check_finds_reaches():
    source = "from optarm.robot.robot import _ZERO\nfrom optarm._validate import as_vector\n" \
             "def f(robot):\n    return robot._frame(None)\n"
    tree = ast.parse(source)
    scanner = Scanner("optarm.ik.example")
    scanner.visit(tree)
    found = private_reaches("optarm.ik.example", tree, scanner.imports)
    assert found == ["optarm.ik.example:1 imports _ZERO from optarm.robot.robot",
                     "optarm.ik.example:4 reads ._frame"]
    outside = private_reaches("benchmarks.x", tree, scanner.imports)
    assert "benchmarks.x:2 imports the private module optarm._validate" in outside


def test_no_module_uses_another_modules_private_names():
    wrong = [reach for name, (tree, imports) in SCANS.items()
             for reach in private_reaches(name, tree, imports)]
    for folder in ("benchmarks", "examples"):
        for path in sorted((ROOT / folder).rglob("*.py")):
            name = f"{folder}.{path.stem}"
            scanner = Scanner(name)
            tree = ast.parse(path.read_text())
            scanner.visit(tree)
            local = {p.stem for p in path.parent.glob("*.py")}  # a script's own helpers
            wrong += [r for r in private_reaches(name, tree, scanner.imports)
                      if not any(f"from {m}" in r for m in local)]
    assert wrong == []


def body_lines(node: ast.FunctionDef) -> int:
    body = node.body
    if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
            and isinstance(body[0].value.value, str):
        body = body[1:]
    if not body:
        return 0
    return node.end_lineno - body[0].lineno + 1


def test_units_stay_small():
    wrong = []
    for name, path in MODULES.items():
        lines = len(path.read_text().splitlines())
        if lines > MAX_MODULE_LINES:
            wrong.append(f"module {name}: {lines} lines")
        tree, _ = SCANS[name]
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) \
                    and body_lines(node) > MAX_FUNCTION_LINES:
                wrong.append(f"function {name}.{node.name}: {body_lines(node)} lines")
            if isinstance(node, ast.ClassDef) \
                    and node.end_lineno - node.lineno + 1 > MAX_CLASS_LINES:
                wrong.append(f"class {name}.{node.name}: {node.end_lineno - node.lineno + 1} lines")
    assert wrong == []


@pytest.mark.parametrize("folder", sorted({p.parent for p in PACKAGE.rglob("*.py")}))
def test_every_package_folder_is_a_package_the_wheel_finds(folder):
    assert (folder / "__init__.py").exists(), f"{folder} has modules but no __init__.py"


def test_the_wheel_finds_every_subpackage_and_data_file():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert "packages" not in config or isinstance(config["packages"], dict), \
        "list packages with [tool.setuptools.packages.find], not by hand"
    assert config["packages"]["find"]["include"] == ["optarm*"]
    data = config["package-data"]["optarm"]
    assert "py.typed" in data and "urdf/*.urdf" in data and "compile/c/*.in" in data
    files = [p.relative_to(PACKAGE).as_posix() for p in PACKAGE.rglob("*")
             if p.is_file() and p.suffix not in (".py", ".pyc") and "__pycache__" not in p.parts]
    missing = [f for f in files if not any(fnmatch.fnmatch(f, glob) for glob in data)]
    assert files and missing == [], f"data files the wheel would miss: {missing}"
