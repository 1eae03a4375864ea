"""The packages' modules form layers (issue 21): no module imports, at any depth and also inside a
function, one that imports it back. Reference: the strongly connected components of the graph
of relative imports (Tarjan), found from the source (ast), not from what happens to be loaded."""
import ast
import collections
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _module_of(folder: Path, path: Path) -> str:
    """Dotted name of ``path`` inside the package ``folder`` ('' for its __init__)."""
    parts = list(path.relative_to(folder).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _resolve(folder: Path, dotted: str) -> Path | None:
    base = folder.joinpath(*dotted.split(".")) if dotted else folder
    for f in (base.with_suffix(".py"), base / "__init__.py"):
        if f.is_file():
            return f
    return None


def _relative_imports(folder: Path):
    """(importing module, imported module, line) for every relative import below ``folder``;
    'from . import x' names module x when x is one, else the package."""
    for p in sorted(folder.rglob("*.py")):
        here = _module_of(folder, p)
        package = here if p.name == "__init__.py" else here.rpartition(".")[0]
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level:
                base = package.split(".") if package else []
                base = base[:len(base) - (node.level - 1)] if node.level > 1 else base
                target = ".".join(base + (node.module.split(".") if node.module else []))
                subs = [f"{target}.{a.name}".lstrip(".") for a in node.names]
                mods = [s for s in subs if _resolve(folder, s) is not None]
                for m in mods or [target]:
                    yield here, m, f"{p.relative_to(folder)}:{node.lineno}"


def _graph(folder: Path) -> dict:
    """Module -> the modules it imports (relative imports; a package's __init__ is its module)."""
    g = collections.defaultdict(set)
    for here, target, _ in _relative_imports(folder):
        g[here].add(target)
        while "." in target:                        # importing a.b runs a's __init__ first,
            target = target.rpartition(".")[0]      # unless a is the importer's own package
            if not (here == target or here.startswith(target + ".")):
                g[here].add(target)
    mods = {_module_of(folder, p) for p in folder.rglob("*.py")}
    return {m: g[m] & mods for m in mods}


def _cycles(g: dict) -> list:
    index, low, stack, on, out, count = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = count[0]
        count[0] += 1
        stack.append(v)
        on.add(v)
        for w in g[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1 or v in g[v]:
                out.append(sorted(comp))
    for v in sorted(g):
        if v not in index:
            visit(v)
    return out


def test_the_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


@pytest.mark.parametrize("package", ["cosim/railcosim", "fmu_src/curvedrail"])
def test_no_import_cycles(package):
    cycles = _cycles(_graph(ROOT / package))
    assert not cycles, f"{package}: modules importing each other: {cycles}"


@pytest.mark.parametrize("package", ["cosim/railcosim", "fmu_src/curvedrail"])
def test_the_groups_form_layers_too(package):
    """The groups by role (subpackages; a top-level module is a group of its own) import each other
    without a cycle either: e.g. railcosim's fmi knows no case file, curvedrail's vehicle no rail
    model (docs/code.md lists the layers)."""
    g = _graph(ROOT / package)
    groups = collections.defaultdict(set)
    for a, bs in g.items():
        groups[a.split(".")[0]] |= {b.split(".")[0] for b in bs} - {a.split(".")[0]}
    cycles = _cycles({k: groups[k] for k in list(groups)})
    assert not cycles, f"{package}: groups importing each other: {cycles}"


@pytest.mark.parametrize("package", ["cosim/railcosim", "fmu_src/curvedrail"])
def test_every_relative_import_names_a_module(package):
    """After a module moves, an import that still names its old place would fail only when it
    runs (some are inside functions that a run may not reach): found here from the source."""
    folder = ROOT / package
    bad = [f"{where}: {target}" for _, target, where in _relative_imports(folder) if _resolve(folder, target) is None]
    assert not bad, f"relative imports of modules that do not exist: {bad}"


def test_every_import_of_the_packages_names_what_exists():
    """Every ``from curvedrail... import x`` / ``from railcosim... import x`` in the repository's
    Python files (also inside functions, which a run may not reach) names a module or an object
    that exists: after the modules moved, a stale name fails here, not in the middle of a run."""
    import importlib

    files = [p for top in ("fmu_src", "cosim", "tests", "bench", "examples") for p in (ROOT / top).rglob("*.py")
             if ".venv" not in p.parts and "egg-info" not in str(p)]
    bad = []
    for p in files:
        for node in ast.walk(ast.parse(p.read_text())):
            if not (isinstance(node, ast.ImportFrom) and node.level == 0 and node.module
                    and node.module.split(".")[0] in ("curvedrail", "railcosim")):
                continue
            try:
                mod = importlib.import_module(node.module)
            except ImportError as exc:
                bad.append(f"{p.relative_to(ROOT)}:{node.lineno}: {node.module} ({exc})")
                continue
            for a in node.names:
                if a.name != "*" and not hasattr(mod, a.name):
                    try:
                        importlib.import_module(f"{node.module}.{a.name}")
                    except ImportError:
                        bad.append(f"{p.relative_to(ROOT)}:{node.lineno}: {node.module}.{a.name}")
    assert not bad, bad
