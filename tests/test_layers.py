"""The architecture's layering: no import cycles among brdfkit's modules, function-level
imports included (``from . import x`` counts as importing the submodule ``x``), and the
plugins import nothing of brdfkit."""

import ast
import os

import pytest

ROOT = os.path.join(os.path.dirname(__file__), "..")


def _modules(package):
    out = {}
    for root, _, files in os.walk(os.path.join(ROOT, package)):
        for f in files:
            if f.endswith(".py"):
                path = os.path.join(root, f)
                name = os.path.relpath(path, ROOT)[:-3].replace(os.sep, ".")
                out[name[:-len(".__init__")] if name.endswith(".__init__") else name] = path
    return out


def _imports(mods):
    """``{module: {modules it imports, anywhere in it}}`` within ``mods``."""
    graph = {}
    for mod, path in mods.items():
        pkg = mod if path.endswith("__init__.py") else mod.rsplit(".", 1)[0]
        edges = set()
        for node in ast.walk(ast.parse(open(path, encoding="utf-8").read())):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    parts = pkg.split(".")[:len(pkg.split(".")) - (node.level - 1)]
                    target = ".".join(parts) + ("." + node.module if node.module else "")
                else:
                    target = node.module or ""
                subs = [f"{target}.{a.name}" for a in node.names
                        if f"{target}.{a.name}" in mods]
                edges.update(subs or [target])
            elif isinstance(node, ast.Import):
                edges.update(a.name for a in node.names)
        graph[mod] = {e for e in edges if e in mods and e != mod}
    return graph


def _cycles(graph):
    """The strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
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
            if len(comp) > 1:
                out.append(sorted(comp))
    for v in graph:
        if v not in index:
            visit(v)
    return out


def test_brdfkit_has_no_import_cycles():
    assert _cycles(_imports(_modules("brdfkit"))) == []


def test_the_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_the_plugins_import_nothing_of_brdfkit():
    for mod, path in _modules("mitsuba_plugins").items():
        for node in ast.walk(ast.parse(open(path, encoding="utf-8").read())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [node.module or ""] if isinstance(node, ast.ImportFrom) and
                     not node.level else [])
            assert not any(n.split(".")[0] == "brdfkit" for n in names), mod


@pytest.mark.slow
def test_a_report_worker_starts_without_the_planner_or_matplotlib():
    """A report worker's start (its setup, then ``brdfkit.report.jobs``, which every
    job's function lives in) imports neither the planner nor matplotlib nor scipy:
    a job that draws or tests imports them itself (docs/performance.md: 0.9 s of
    every worker's start)."""
    import subprocess
    import sys
    heavy = ("matplotlib.pyplot", "scipy.special", "brdfkit.report.run", "brdfkit.report.spec")
    code = ("import sys; from brdfkit.pool import init_worker; init_worker('llvm_ad_rgb'); "
            "import brdfkit.report.jobs; "
            f"print([m for m in {heavy!r} if m in sys.modules])")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       cwd=ROOT, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]", r.stdout
    code = "from brdfkit.report import load_spec, run_report; print(load_spec.__module__)"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       cwd=ROOT, timeout=120)
    assert r.stdout.strip() == "brdfkit.report.spec", r.stderr
