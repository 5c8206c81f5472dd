"""The layering of docs/design.md, checked on the source: imports point down only (solvers → models → train →
safelang), counting imports inside functions; no module circle; solvers/ needs nothing but torch, numpy and
OpenCV's array routines; the library never imports benchmarks/."""
import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LAYERS = ("solvers", "models", "train", "safelang")            # each may import the ones before it
SOLVER_THIRD_PARTY = {"torch", "numpy", "cv2"}


def import_graph(root: Path, packages=LAYERS + ("benchmarks",)) -> tuple[dict[str, set[str]], dict[str, set[str]]]:
    """``(graph, external)``: for every module of ``packages`` under ``root``, the project modules it imports
    (anywhere in the file) and the top-level names of everything else it imports."""
    files = {}
    for pkg in packages:
        for f in (root / pkg).rglob("*.py"):
            parts = list(f.relative_to(root).with_suffix("").parts)
            files[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = f
    graph, external = {}, {}
    for name, f in files.items():
        package = name if f.name == "__init__.py" else name.rpartition(".")[0]
        targets = set()
        for node in ast.walk(ast.parse(f.read_text(), str(f))):
            if isinstance(node, ast.Import):
                targets |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.split(".")[:len(package.split(".")) - node.level + 1]
                    base = ".".join(up + ([node.module] if node.module else []))
                targets |= {base} | {f"{base}.{a.name}" for a in node.names}
        graph[name], external[name] = set(), set()
        for target in targets:
            module = target
            while module and module not in files:
                module = module.rpartition(".")[0]
            if module:
                if module != name:
                    graph[name].add(module)
            elif target.split(".")[0] not in packages:
                external[name].add(target.split(".")[0])
    return graph, external


def upward_imports(graph: dict[str, set[str]]) -> list[str]:
    rank = {p: k for k, p in enumerate(LAYERS)}
    out = []
    for module, deps in graph.items():
        top = module.split(".")[0]
        for dep in deps:
            below = dep.split(".")[0]
            if top == "benchmarks":
                continue
            if below == "benchmarks" or rank[below] > rank[top]:
                out.append(f"{module} -> {dep}")
    return sorted(out)


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, found, counter = {}, {}, [], set(), [], [0]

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
            component = []
            while True:
                w = stack.pop()
                on.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    sys.setrecursionlimit(max(10_000, sys.getrecursionlimit()))
    for v in graph:
        if v not in index:
            visit(v)
    return found


def test_imports_point_down_and_form_no_circle():
    graph, external = import_graph(ROOT)
    assert {"safelang.run", "train.deepreach", "models.neural_value", "solvers.grid"} <= set(graph)
    assert upward_imports(graph) == []
    assert circles(graph) == []
    stdlib = set(sys.stdlib_module_names) | {"__future__"}
    for module, names in external.items():
        if module.startswith("solvers"):
            assert names - stdlib <= SOLVER_THIRD_PARTY, f"{module} imports {sorted(names - stdlib)}"


def test_the_checker_finds_an_upward_import_a_circle_and_a_function_level_import(tmp_path):
    for pkg in LAYERS + ("benchmarks",):
        (tmp_path / pkg).mkdir()
        (tmp_path / pkg / "__init__.py").write_text("")
    (tmp_path / "solvers" / "a.py").write_text("import torch\n\ndef f():\n    from train import b\n")
    (tmp_path / "train" / "b.py").write_text("from ..solvers import a\n")
    (tmp_path / "safelang" / "c.py").write_text("from safelang.d import x\n")
    (tmp_path / "safelang" / "d.py").write_text("def g():\n    import safelang.c\n")
    graph, _ = import_graph(tmp_path)
    assert "solvers.a" in graph["train.b"]                              # relative imports resolved
    assert upward_imports(graph) == ["solvers.a -> train", "solvers.a -> train.b"]
    assert sorted(map(tuple, circles(graph))) == [("safelang.c", "safelang.d"), ("solvers.a", "train.b")]
