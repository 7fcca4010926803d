"""The code's layers, read from every module's imports (the AST: function-local, TYPE_CHECKING and
try/except imports included, so a local import cannot hide a circle).

- no import circle among the project's modules;
- each package imports only from the layers below it: ``hydro_env`` < ``agents`` < ``experiments``;
- a script in ``experiments/`` never imports another script (a package, such as ``experiments.bench``,
  is one job and may import its own modules);
- the scripted controllers reach no learned-agent module, through any chain of imports;
- module file names are unique across the packages.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("hydro_env", "agents", "experiments")
LAYER = {name: i for i, name in enumerate(PACKAGES)}
# the scripted side: the paper's laws, their registry and the model-based controllers
SCRIPTED = ("agents.c1", "agents.c2", "agents.pid", "agents.controller", "agents.barrier_transform",
            "agents.integrators", "agents.prescribed_time", "agents.rollout", "agents.policy",
            "agents.mpc", "agents.iterative_learning", "agents.integral_action")
LEARNED = ("agents.sac", "agents.sbx_sac", "agents.residual", "agents.training", "agents.hyperparams",
           "agents.selection", "agents.policy_file", "agents.sb3_vec_env", "agents.residual_departures")


def _modules() -> dict[str, Path]:
    mods = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            mods[name] = path
    return mods


MODULES = _modules()


def _imports(name: str) -> set[str]:
    """The project modules ``name`` imports, anywhere in its file."""
    tree = ast.parse(MODULES[name].read_text(encoding="utf-8"))
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            targets = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        else:
            continue
        for t in targets:
            # `import a.b.c` binds a.b.c; keep the longest prefix that is a project module
            while t and t not in MODULES:
                t = t.rpartition(".")[0]
            if t and t != name:
                found.add(t)
    return found


GRAPH = {name: _imports(name) for name in MODULES}


def _package_parents(name: str) -> set[str]:
    parts = name.split(".")
    return {".".join(parts[:i]) for i in range(1, len(parts))}


def test_the_graph_is_read():
    # the reader sees what the files say: the env imports its core, a controller its law
    assert "hydro_env.core" in GRAPH["hydro_env.env"]
    assert "agents.c1" in GRAPH["agents.controller"]
    assert len(MODULES) > 60


def test_no_import_circle():
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    circles: list[list[str]] = []
    counter = iter(range(10**6))

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = next(counter)
        stack.append(v)
        on.add(v)
        for w in GRAPH[v] - _package_parents(v):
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
                circles.append(sorted(comp))

    for v in GRAPH:
        if v not in index:
            visit(v)
    assert not circles, f"import circles: {circles}"


@pytest.mark.parametrize("name", sorted(MODULES))
def test_each_layer_imports_only_from_below(name):
    mine = LAYER[name.split(".")[0]]
    above = sorted(d for d in GRAPH[name] if LAYER[d.split(".")[0]] > mine)
    assert not above, f"{name} imports from a layer above it: {above}"


def test_no_script_imports_another_script():
    bad = []
    for name, deps in GRAPH.items():
        if not name.startswith("experiments."):
            continue
        job = name.split(".")[:2]  # experiments.<job>[.<module>]: a package is one job
        for d in deps:
            if d.startswith("experiments.") and d.split(".")[:2] != job and d not in _package_parents(name):
                bad.append((name, d))
    assert not bad, f"scripts importing other scripts: {bad}"


def test_scripted_controllers_reach_no_learned_module():
    for start in SCRIPTED:
        if start not in MODULES:
            continue
        seen, todo = set(), [start]
        while todo:
            v = todo.pop()
            for w in GRAPH[v]:
                if w not in seen:
                    seen.add(w)
                    todo.append(w)
        reached = sorted(seen & set(LEARNED))
        assert not reached, f"{start} reaches learned modules {reached}"


def test_module_file_names_are_unique_across_packages():
    by_name: dict[str, list[str]] = {}
    for name, path in MODULES.items():
        if path.name in ("__init__.py", "__main__.py"):
            continue
        by_name.setdefault(path.stem, []).append(name)
    clashes = {k: v for k, v in by_name.items() if len(v) > 1}
    assert not clashes, f"module names used twice: {clashes}"
