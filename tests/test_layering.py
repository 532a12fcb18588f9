"""fjfsim's layering, read from its source: the core never imports a plugin, fjfsim.checks is a leaf, and the
modules import each other without a circle (one works only by the order the modules happen to load in, or by
an import moved into a function)."""

import ast
from pathlib import Path

import fjfsim

PACKAGE = Path(fjfsim.__file__).parent
PLUGIN_PACKAGES = ("fjfsim_scenes", "fjfsim_extensions", "hydra_plugins")


def module_name(path: Path) -> str:
    parts = ["fjfsim", *path.relative_to(PACKAGE).with_suffix("").parts]
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def imported(path: Path, module: str) -> set[str]:
    """Absolute names ``module`` imports anywhere (in functions too: a function-level import only hides a
    circle), except under ``if TYPE_CHECKING:`` (names for annotations, never imported at run time)."""
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            node.body = []
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            names.add(base)
            names.update(f"{base}.{alias.name}" for alias in node.names)  # "from pkg import submodule"
    return names


def test_the_core_never_imports_a_plugin():
    offending = {m: sorted(n for n in imported(p, m) if n.split(".")[0] in PLUGIN_PACKAGES)
                 for m, p in modules().items()}
    assert not {m: n for m, n in offending.items() if n}


def test_checks_is_a_leaf():
    """fjfsim.checks imports only the other leaf, fjfsim.errors (its ParameterError is a UserError)."""
    names = imported(PACKAGE / "checks.py", "fjfsim.checks")
    assert not [n for n in names if n.split(".")[0] == "fjfsim" and not n.startswith("fjfsim.errors")]
    assert not [n for n in imported(PACKAGE / "errors.py", "fjfsim.errors") if n.split(".")[0] == "fjfsim"]


def test_the_modules_of_fjfsim_import_each_other_without_a_circle():
    known = modules()
    graph = {m: {n for n in imported(p, m) if n in known and n != m} for m, p in known.items()}
    # importing fjfsim.a.b runs fjfsim/__init__ and fjfsim/a/__init__ first: those are not edges of fjfsim.a.b
    graph = {m: {n for n in deps if not m.startswith(n + ".")} for m, deps in graph.items()}
    state, stack = {}, []

    def visit(m):
        state[m] = "open"
        stack.append(m)
        for n in sorted(graph[m]):
            if state.get(n) == "open":
                raise AssertionError("import circle: " + " -> ".join(stack[stack.index(n):] + [n]))
            if n not in state:
                visit(n)
        stack.pop()
        state[m] = "done"

    for m in sorted(graph):
        if m not in state:
            visit(m)
