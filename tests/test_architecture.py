"""The package's import graph runs one way (DESIGN §5b), read from the source: no upward import,
no cycle, and the package's own modules imported at the top of each file."""

import ast
from functools import lru_cache
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "dcbf_zoo"

LAYERS = (
    ("_version", "configs", "files", "places", "display"),
    ("jobs",),
    ("sim", "barriers"),
    ("control", "envs"),
    ("rollout",),
    ("data",),
    ("runtime", "training"),
    ("zoo",),
    ("evaluation",),
    ("refinement",),
    ("cli",),
)
RANK = {name: rank for rank, names in enumerate(LAYERS) for name in names}
HEAVY = {"dcbf_zoo.barriers.modeling_dcbf", "dcbf_zoo.training", "dcbf_zoo.training.module", "dcbf_zoo.training.datamodule"}
"""Modules that import torch or Lightning when imported: the only ones a function may import."""
LAZY_PACKAGES = {"dcbf_zoo", "dcbf_zoo.barriers", "dcbf_zoo.training"}
"""Packages whose `__getattr__` loads their heavy members on first use."""


def imports(path: Path, root: Path) -> list[tuple[str, bool]]:
    """(imported module of the package, whether the import is inside a function) for each import in a file."""
    tree = ast.parse(path.read_text())
    inside = {id(n) for f in ast.walk(tree) if isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef)) for n in ast.walk(f)}
    top = root.name
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").split(".")[0] == top:
            for alias in node.names:
                as_module = f"{node.module}.{alias.name}"  # `from package import module`
                is_module = (root.parent / (as_module.replace(".", "/") + ".py")).exists() or (root.parent / as_module.replace(".", "/")).is_dir()
                found.append((as_module if is_module else node.module, id(node) in inside))
        elif isinstance(node, ast.Import):
            found += [(a.name, id(node) in inside) for a in node.names if a.name.split(".")[0] == top]
    return found


@lru_cache(maxsize=4)
def graph(root: Path) -> dict[str, tuple[tuple[str, bool], ...]]:
    modules = {}
    for path in sorted(root.rglob("*.py")):
        parts = path.relative_to(root.parent).with_suffix("").parts
        modules[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = tuple(imports(path, root))
    return modules


def layer(module: str) -> str:
    return module.split(".")[1] if "." in module else ""


def upward_imports(root: Path) -> list[str]:
    found = []
    for module, targets in graph(root).items():
        if module == root.name:
            continue  # the root registers the env and names the lazy public surface
        for target, _ in targets:
            src, dst = layer(module), layer(target)
            if dst == "":
                found.append(f"{module} imports the root package (import {root.name}._version instead)")
            elif src not in RANK or dst not in RANK:
                found.append(f"{module} -> {target}: place {sorted({src, dst} - set(RANK))} in LAYERS")
            elif src != dst and RANK[dst] >= RANK[src]:
                found.append(f"{module} ({src}, layer {RANK[src]}) imports {target} ({dst}, layer {RANK[dst]})")
    return found


def cycles(root: Path) -> list[str]:
    modules = graph(root)
    edges = {m: sorted({t for t, _ in ts if t in modules}) for m, ts in modules.items()}
    state: dict[str, int] = {}
    found = []

    def visit(node: str, path: list[str]) -> None:
        state[node] = 1
        for nxt in edges[node]:
            if state.get(nxt) == 1:
                found.append(" -> ".join(path[path.index(nxt) :] + [nxt]))
            elif nxt not in state:
                visit(nxt, path + [nxt])
        state[node] = 2

    for module in edges:
        if module not in state:
            visit(module, [module])
    return found


def hidden_imports(root: Path) -> list[str]:
    return [
        f"{module} imports {target} inside a function"
        for module, targets in graph(root).items()
        for target, inside in targets
        if inside and target not in HEAVY and module not in LAZY_PACKAGES
    ]


def test_imports_only_run_down_the_layers():
    assert upward_imports(PACKAGE) == []


def test_no_import_cycle_between_modules():
    assert cycles(PACKAGE) == []


def test_the_package_imports_its_own_modules_at_the_top_but_for_the_heavy_ones():
    assert hidden_imports(PACKAGE) == []


def test_the_rules_catch_an_upward_import_a_cycle_and_a_hidden_import(tmp_path):
    fake = tmp_path / "dcbf_zoo"
    for sub in ("sim", "control"):
        (fake / sub).mkdir(parents=True)
        (fake / sub / "__init__.py").write_text("")
    (fake / "__init__.py").write_text("")
    (fake / "sim" / "world.py").write_text("from dcbf_zoo.control.base import Controller\n")
    (fake / "control" / "base.py").write_text("from dcbf_zoo.sim.world import World\n\ndef f():\n    from dcbf_zoo.sim import world\n")
    assert upward_imports(fake) == ["dcbf_zoo.sim.world (sim, layer 2) imports dcbf_zoo.control.base (control, layer 3)"]
    assert cycles(fake) == ["dcbf_zoo.control.base -> dcbf_zoo.sim.world -> dcbf_zoo.control.base"]
    assert hidden_imports(fake) == ["dcbf_zoo.control.base imports dcbf_zoo.sim.world inside a function"]
