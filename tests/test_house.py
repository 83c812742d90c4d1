"""The house: no import circles inside the package, modules of a readable size."""

import ast
import os

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: folders and the package names they install as (pyproject's package-dir)
PACKAGES = {"sca_gym": "sca_gym", "envs": "sca_gym.envs", "planners": "sca_gym.planners",
            "models": "sca_gym.models"}
EXTENSIONS = {"sca_gym.boundary._native"}  #: compiled modules: leaves of the graph
#: modules allowed past ~400 lines, and why
LONG: dict[str, str] = {}


def _modules() -> dict[str, str]:
    out = {}
    for folder, package in PACKAGES.items():
        for dirpath, _, files in os.walk(os.path.join(ROOT, folder)):
            for f in files:
                if f.endswith(".py"):
                    rel = os.path.relpath(os.path.join(dirpath, f), os.path.join(ROOT, folder))
                    parts = rel[:-3].split(os.sep)
                    if parts[-1] == "__init__":
                        parts = parts[:-1]
                    out[".".join([package, *parts]) if parts else package] = os.path.join(
                        dirpath, f)
    return out


def _imports(name: str, path: str, modules: dict[str, str]) -> set[str]:
    """Modules of the package that ``name`` imports anywhere (module level, inside
    functions, under TYPE_CHECKING: every arrow of the house's drawing)."""
    tree = ast.parse(open(path).read())
    package = name if path.endswith("__init__.py") else name.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(tree):
        targets = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")
                anchor = anchor[:len(anchor) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            # a submodule when the name is one, else an attribute of the module itself
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules
                       or f"{base}.{a.name}" in EXTENSIONS else base for a in node.names]
        for t in targets:
            if t in EXTENSIONS:
                found.add(t)
                continue
            while t and t not in modules:
                t = t.rsplit(".", 1)[0] if "." in t else ""
            if t and t != name:
                found.add(t)
    return found


def test_no_import_circle_inside_the_package():
    modules = _modules()
    graph = {m: _imports(m, p, modules) for m, p in modules.items()}
    graph.update({e: set() for e in EXTENSIONS})
    # a package importing its own submodules is the normal downward arrow; a submodule
    # importing its package back (an upward arrow) closes a circle
    cycles = []
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for n in sorted(graph[m]):
            if state.get(n) == 1:
                cycles.append(stack[stack.index(n):] + [n])
            elif n not in state:
                visit(n)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)
    assert not cycles, "import circles: " + "; ".join(" -> ".join(c) for c in cycles)


def test_modules_stay_readable():
    long = {m: sum(1 for _ in open(p)) for m, p in _modules().items()}
    too_long = {m: n for m, n in long.items() if n > 420 and m not in LONG}
    assert not too_long, too_long
