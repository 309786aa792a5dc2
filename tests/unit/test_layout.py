"""The layout holds its shape: the solver (``dem_core``) imports nothing from the laboratory
wing (``lab``) nor from the analysis packages; no import circle among the project's modules
(lazy imports included); no project file loaded by path (importlib's ``spec_from_file_location``)."""
import ast
import pathlib

from paths import REPO

ROOT = REPO
PACKAGES = ("dem_core", "energy", "postprocess", "grainlab", "lab")


def modules():
    """{dotted module name: path} of every project module."""
    out = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


def imports(name, path, top_level_only):
    """The project modules ``name`` imports (resolving relative imports); with
    ``top_level_only`` only the statements of the module body (what runs at import time)."""
    tree = ast.parse(path.read_text())
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    nodes = tree.body if top_level_only else list(ast.walk(tree))
    known = modules()
    found = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module
            # ``from pkg import mod`` imports the module pkg.mod; ``from mod import name`` the module
            subs = {f"{mod}.{a.name}" for a in node.names} & set(known)
            found.update(subs if subs else {mod})
    return {m for m in found if m in known and m != name}


def test_the_solver_imports_no_tool_and_no_analysis():
    bad = []
    for name, path in modules().items():
        if name.split(".")[0] != "dem_core":
            continue
        for m in imports(name, path, top_level_only=False):
            if m.split(".")[0] in ("lab", "energy", "postprocess", "grainlab"):
                bad.append(f"{name} imports {m}")
    assert not bad, "\n".join(bad)


def circles(graph):
    """The import circles of a graph {module: {modules it imports}}, each as "a -> b -> a"."""
    state, found = {}, []

    def visit(node, stack):
        state[node] = "open"
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == "open":
                found.append(" -> ".join(stack[stack.index(nxt):] + [nxt]))
            elif nxt not in state:
                visit(nxt, stack + [nxt])
        state[node] = "done"

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
    return found


def test_no_import_circle():
    # every import counts, the lazy ones inside functions too: a lazy import is a way to
    # delay a dependency, not to make a circle harmless
    graph = {name: imports(name, path, top_level_only=False) for name, path in modules().items()}
    found = circles(graph)
    assert not found, "import circles:\n" + "\n".join(found)


def test_the_finders_find_what_they_look_for():
    # (the tests above would pass vacuously if imports() or circles() found nothing)
    known = modules()
    assert "dem_core.output" in imports("dem_core.api", known["dem_core.api"], True)
    assert "lab.bench" in imports("lab.bench_threads", known["lab.bench_threads"], False)
    assert circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == ["a -> b -> c -> a"]


#: files that load by path on purpose, and why
LOADS_BY_PATH = {
    # two checkouts' dem_core side by side, each under a name of its own, in the benchmark's
    # fresh process: the in-process A/B (``grainlab bench --against REV --in-process``)
    "lab/bench/inprocess.py",
}


def test_no_project_file_is_loaded_by_path():
    bad = [str(p.relative_to(ROOT)) for p in modules().values()
           if "spec_from_file_location" in p.read_text() and str(p.relative_to(ROOT)) not in LOADS_BY_PATH]
    assert not bad, bad


MAX_LINES = 400


def test_no_project_file_is_over_400_lines():
    """A module a reader can hold: every project file (outside tests) at most ``MAX_LINES``."""
    long = {str(p.relative_to(ROOT)): n for p in modules().values()
            if (n := len(p.read_text().splitlines())) > MAX_LINES}
    assert long == {}
