"""The packages' modules form layers (issue 21): no module imports, at any depth and also inside a
function, one that imports it back. Reference: the strongly connected components of the graph
of relative imports (Tarjan), found from the source (ast), not from what happens to be loaded."""
import ast
import collections
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _graph(folder: Path) -> dict:
    mods = {p.stem for p in folder.glob("*.py")}
    g = collections.defaultdict(set)
    for p in folder.glob("*.py"):
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level == 1:
                if node.module:
                    g[p.stem].add(node.module.split(".")[0])
                else:
                    g[p.stem].update(a.name for a in node.names if a.name in mods)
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
