"""The import directions of docs/ARCHITECTURE.md hold for every module of udga/."""

from __future__ import annotations

import ast
import re
import shutil
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "udga"
LAYERS = ("config", "utils", "portable", "geometry", "ops", "data", "models", "losses", "adapters", "evaluation", "drawing",
          "diagnostics", "engine", "runtime", "deploy", "results", "experiments", "benchmarks")
# The pseudo-layer ``runtime``: the torch-free modules of udga/deploy/ (what a vehicle runs beside an exported file).
RUNTIME_MODULES = ("udga.deploy.rig", "udga.deploy.runtime", "udga.deploy.infer_onnx")


def parse_rules(doc: str) -> dict[str, set[str]]:
    """The import-rules table of ARCHITECTURE.md: layer -> layers (and tokens) it may import."""
    block = doc.split("<!-- import-rules:start -->")[1].split("<!-- import-rules:end -->")[0]
    rules = {}
    for line in block.strip().splitlines()[2:]:
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        allowed = {t.strip() for t in re.split(r",", cells[1]) if t.strip() and not t.strip().startswith("(")}
        rules[cells[0]] = allowed
    return rules


def module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def layer_of(module: str) -> str | None:
    """'sections' for udga/<pkg>/config.py, 'runtime' for the torch-free deploy modules (``RUNTIME_MODULES``), else
    the first component under udga."""
    parts = module.split(".")
    if parts[0] != "udga":
        return None
    if len(parts) == 1:
        return "root"
    if len(parts) >= 3 and parts[2] == "config" and parts[1] in LAYERS:
        return "sections"
    if ".".join(parts[:3]) in RUNTIME_MODULES:
        return "runtime"
    return parts[1]


def _absolute(node: ast.ImportFrom, path: Path) -> str:
    """The absolute module of a ``from`` import (relative ones resolved against ``path``)."""
    if not node.level:
        return node.module or ""
    here = module_name(path).split(".")
    base = here if path.name == "__init__.py" else here[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def imports_of(path: Path) -> list[tuple[int, str]]:
    """(line, absolute module) for every import statement anywhere in the file."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            mod = _absolute(node, path)
            found.append((node.lineno, mod))
            # 'from udga.data import config' imports the submodule udga.data.config
            for alias in node.names:  # kept only where it names a module (see is_module)
                found.append((node.lineno, f"{mod}.{alias.name}"))
    return found


def is_module(mod: str) -> bool:
    path = ROOT.joinpath(*mod.split("."))
    return path.with_suffix(".py").is_file() or (path / "__init__.py").is_file()


def violations() -> list[str]:
    rules = parse_rules((ROOT / "docs" / "ARCHITECTURE.md").read_text(encoding="utf-8"))
    stdlib = set(sys.stdlib_module_names) | {"__future__"}
    bad = []
    for path in sorted(PKG.rglob("*.py")):
        me = module_name(path)
        my_layer = layer_of(me)
        if my_layer == "root":
            continue
        allowed = rules.get(my_layer)
        assert allowed is not None, f"{path}: layer '{my_layer}' is not in docs/ARCHITECTURE.md"
        for line, mod in imports_of(path):
            top = mod.split(".")[0]
            where = f"{path.relative_to(ROOT)}:{line}"
            if top == "tools":
                bad.append(f"{where}: imports tools ({mod}); nothing imports tools")
                continue
            if top != "udga":
                if "stdlib" in allowed and top not in stdlib and top not in allowed:
                    bad.append(f"{where}: {me} ({my_layer}) imports third-party '{mod}'")
                continue
            if mod == "udga" or not is_module(mod):
                continue  # the package root, or an attribute of a module already checked
            target = layer_of(mod)
            if target in (my_layer, "root") or target in allowed:
                continue
            bad.append(f"{where}: {me} ({my_layer}) imports {mod} ({target}); allowed: {sorted(allowed)}")
    return bad


def test_import_directions_hold():
    bad = violations()
    assert not bad, "imports against docs/ARCHITECTURE.md:\n" + "\n".join(bad)


def test_rules_cover_every_layer():
    rules = parse_rules((ROOT / "docs" / "ARCHITECTURE.md").read_text(encoding="utf-8"))
    assert set(LAYERS) | {"sections"} == set(rules)


@pytest.fixture
def tree_copy(tmp_path, monkeypatch) -> Path:
    """The checkers pointed at a copy of ``udga/`` and docs/ARCHITECTURE.md in ``tmp_path`` (its ``udga``): a probe
    module planted there never appears in the repository, where another test (or another test process) may be
    reading or copying the package at the same time."""
    shutil.copytree(PKG, tmp_path / "udga", ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    (tmp_path / "docs").mkdir()
    shutil.copy2(ROOT / "docs" / "ARCHITECTURE.md", tmp_path / "docs" / "ARCHITECTURE.md")
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    monkeypatch.setattr(sys.modules[__name__], "PKG", tmp_path / "udga")
    return tmp_path / "udga"


def test_checker_catches_a_bad_import(tree_copy):
    """The checker itself fails on a models -> data import (so the test above can fail), on the engine importing
    the deploy layer above it, and on a torch-free runtime module importing torch or the engine."""
    (tree_copy / "models" / "_arch_probe_tmp.py").write_text("from udga.data import dataset\nimport udga.engine\n", encoding="utf-8")
    (tree_copy / "engine" / "_arch_probe_tmp.py").write_text("from udga.deploy import infer\nimport udga.deploy.runtime\n",
                                                             encoding="utf-8")
    runtime = tree_copy / "deploy" / "runtime.py"
    runtime.write_text(runtime.read_text(encoding="utf-8") + "\nimport torch\nfrom udga.engine import build\n", encoding="utf-8")
    bad = violations()
    assert any("_arch_probe_tmp" in b and "udga.data" in b for b in bad)
    assert any("models/_arch_probe_tmp" in b and "udga.engine" in b for b in bad)
    assert any("engine/_arch_probe_tmp" in b and "udga.deploy.infer (deploy)" in b for b in bad)
    assert any("engine/_arch_probe_tmp" in b and "udga.deploy.runtime (runtime)" in b for b in bad)
    assert any("deploy/runtime.py" in b and "third-party 'torch'" in b for b in bad)
    assert any("deploy/runtime.py" in b and "udga.engine.build (engine)" in b for b in bad)


@pytest.mark.parametrize("tool", sorted((ROOT / "tools").glob("*.py")), ids=lambda p: p.name)
def test_tools_are_thin(tool):
    lines = tool.read_text(encoding="utf-8").count("\n")
    assert lines < 150, f"{tool.name} has {lines} lines; move logic into udga.engine"


# ----------------------------------------------------------------------------- import cycles

# A function-level import of a udga module is allowed only here, with its reason: where the module-level
# import would close an import cycle or import a heavy optional dependency. Keys: (file, imported module).
_CYCLE = "a module-level import closes an import cycle"
FUNCTION_IMPORTS_ALLOWED: dict[tuple[str, str], str] = {}  # none left: udga.engine.build broke the engine's cycles


def udga_imports(path: Path) -> list[tuple[int, str, bool]]:
    """(line, udga module, inside a function) for every runtime import of a udga module in ``path``.

    ``from pkg import name`` counts as an import of ``pkg.name`` where that is a module, else of
    ``pkg``; imports under ``if TYPE_CHECKING:`` are left out (they never run).
    """
    found: list[tuple[int, str, bool]] = []

    def visit(node: ast.AST, in_function: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and "TYPE_CHECKING" in ast.unparse(child.test):
                for stmt in child.orelse:
                    visit(stmt, in_function)
                continue
            if isinstance(child, ast.Import):
                mods = [alias.name for alias in child.names]
            elif isinstance(child, ast.ImportFrom):
                base = _absolute(child, path)
                mods = [f"{base}.{a.name}" if is_module(f"{base}.{a.name}") else base for a in child.names]
            else:
                visit(child, in_function or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)))
                continue
            found.extend((child.lineno, m, in_function) for m in dict.fromkeys(mods)
                         if m.split(".")[0] == "udga" and is_module(m))

    visit(ast.parse(path.read_text(encoding="utf-8"), filename=str(path)), False)
    return found


def module_graph() -> dict[str, set[str]]:
    """module -> the udga modules it imports at module level (what runs when it is imported)."""
    graph = {}
    for path in sorted(PKG.rglob("*.py")):
        me = module_name(path)
        graph[me] = {m for _, m, in_function in udga_imports(path) if not in_function and m != me}
    return graph


def find_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The import cycles of ``graph``, one per strongly connected component (Tarjan), each as a path
    ``a -> b -> ... -> a`` through that component."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[list[str]] = []

    def connect(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                connect(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                components.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            connect(v)
    return [_cycle_path(graph, comp) for comp in components]


def _cycle_path(graph: dict[str, set[str]], comp: list[str]) -> list[str]:
    """One cycle through the first module of a strongly connected component (breadth-first, shortest)."""
    start, members = comp[0], set(comp)
    parent: dict[str, str] = {}
    queue = [start]
    while queue:
        v = queue.pop(0)
        for w in sorted(graph[v] & members):
            if w == start:
                path = [v]
                while path[-1] != start:
                    path.append(parent[path[-1]])
                return [*reversed(path), start]
            if w not in parent:
                parent[w] = v
                queue.append(w)
    raise AssertionError(f"no cycle through {start}")  # a component of more than one module has one


def function_level_imports() -> list[tuple[str, int, str]]:
    """(file, line, module) of every function-level import of a udga module inside udga/."""
    return [(str(path.relative_to(ROOT)), line, mod) for path in sorted(PKG.rglob("*.py"))
            for line, mod, in_function in udga_imports(path) if in_function]


def test_no_import_cycles():
    cycles = find_cycles(module_graph())
    assert not cycles, "module-level import cycles:\n" + "\n".join(" -> ".join(c) for c in cycles)


def test_function_level_imports_are_the_allowed_ones():
    """A function-level ``import udga.x`` hides a cycle or a slow import; each one left has a reason above."""
    found = function_level_imports()
    bad = [f"{f}:{line}: imports {mod} inside a function; import it at module level (or add it, with the cycle or "
           f"heavy optional dependency it avoids, to FUNCTION_IMPORTS_ALLOWED)"
           for f, line, mod in found if (f, mod) not in FUNCTION_IMPORTS_ALLOWED]
    used = {(f, mod) for f, _, mod in found}
    stale = [f"{key}: allowed but no longer imported inside a function; remove the entry"
             for key in FUNCTION_IMPORTS_ALLOWED if key not in used]
    assert not bad + stale, "\n".join(bad + stale)


def test_allowed_cycle_imports_do_close_a_cycle():
    """The entries that name a cycle are true: at module level, each would close one."""
    graph = module_graph()
    for (f, mod), why in FUNCTION_IMPORTS_ALLOWED.items():
        if why.startswith(_CYCLE):
            me = module_name(ROOT / f)
            assert any(me in c for c in find_cycles({**graph, me: graph[me] | {mod}})), (f, mod)


def test_checkers_catch_a_cycle_and_a_function_level_import(tree_copy):
    """The cycle and function-level checks themselves fail on a planted cycle (so the tests above can fail)."""
    (tree_copy / "models" / "_cycle_probe_a.py").write_text("import udga.models._cycle_probe_b\n", encoding="utf-8")
    (tree_copy / "models" / "_cycle_probe_b.py").write_text(
        "from udga.models import _cycle_probe_a\n\n\ndef f():\n    from udga.models import build\n", encoding="utf-8")
    cycles, calls = find_cycles(module_graph()), function_level_imports()
    assert ["udga.models._cycle_probe_a", "udga.models._cycle_probe_b", "udga.models._cycle_probe_a"] in cycles
    assert ("udga/models/_cycle_probe_b.py", 5, "udga.models.build") in calls


def test_package_inits_of_config_sections_import_nothing():
    """Importing a section (``udga/<pkg>/config.py``) runs its package's ``__init__`` first: that ``__init__``
    holds its docstring only, so a section (and the root schema) stays standard-library only."""
    for init in sorted(PKG.glob("*/__init__.py")):
        if (init.parent / "config.py").is_file():
            body = ast.parse(init.read_text(encoding="utf-8")).body
            assert all(isinstance(n, ast.Expr) and isinstance(n.value, ast.Constant) for n in body), (
                f"{init.relative_to(ROOT)} has statements besides its docstring; import public names from the "
                "module that defines them")


# ----------------------------------------------------------------------------- the layout table


def layout_rows() -> dict[str, str]:
    """The Layout table of ARCHITECTURE.md: first cell (a folder, a file or ``udga/<pkg>/config.py``) -> text."""
    doc = (ROOT / "docs" / "ARCHITECTURE.md").read_text(encoding="utf-8")
    table = doc.split("## Layout")[1].split("\n## ")[0]
    rows = {}
    for line in table.splitlines():
        if line.startswith("| `"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            rows[cells[0].strip("`")] = cells[1]
    return rows


def test_every_module_is_in_the_layout_table():
    """Each module of udga/ and tools/ is named in the row of its folder (or has a row of its own)."""
    rows = layout_rows()
    missing = []
    for path in sorted(PKG.rglob("*.py")) + sorted((ROOT / "tools").glob("*.py")):
        rel = path.relative_to(ROOT)
        if path.name == "__init__.py" or rel.as_posix() in rows:
            continue
        if path.name == "config.py" and rel.parent.parent == Path("udga"):
            continue  # a section: the row udga/<pkg>/config.py
        text = rows.get(rel.parent.as_posix() + "/", "")
        if not re.search(rf"(?<![\w/]){re.escape(path.name)}", text):
            missing.append(rel.as_posix())
    assert "udga/<pkg>/config.py" in rows
    assert not missing, f"modules missing from the Layout table of docs/ARCHITECTURE.md: {missing}"


# ----------------------------------------------------------------------------- the torch-free deploy modules

HEAVY = {"torch", "torchvision", "scipy", "orjson"}  # never imported by a module the runtime modules reach
MODEL_CODE = {"models", "losses", "adapters", "ops", "engine", "deploy", "drawing", "diagnostics", "results", "experiments",
              "benchmarks"}  # layers the runtime modules never reach (udga's model code and everything built on it)
RUNTIME_ONLY = {"udga/deploy/runtime.py", "udga/deploy/rig.py"}  # these import numpy, OpenCV, onnxruntime only
RUNTIME_THIRD_PARTY = {"numpy", "cv2", "onnxruntime"}


def module_level_imports(path: Path) -> set[str]:
    """Every module imported when ``path`` is imported (outside functions and ``if TYPE_CHECKING:``)."""
    found: set[str] = set()

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda, ast.ClassDef)):
                if isinstance(child, ast.ClassDef):
                    visit(child)
                continue
            if isinstance(child, ast.If) and "TYPE_CHECKING" in ast.unparse(child.test):
                continue
            if isinstance(child, ast.Import):
                found.update(alias.name for alias in child.names)
            elif isinstance(child, ast.ImportFrom):
                found.add(_absolute(child, path))
            else:
                visit(child)

    visit(ast.parse(path.read_text(encoding="utf-8"), filename=str(path)))
    return found


def _with_packages(module: str) -> list[str]:
    """``udga.a.b`` and the packages whose ``__init__`` importing it runs first (``udga``, ``udga.a``)."""
    parts = module.split(".")
    return [".".join(parts[:i]) for i in range(1, len(parts) + 1)]


def runtime_reach() -> set[str]:
    """The udga modules that importing the runtime modules runs (module-level imports, package ``__init__``s)."""
    graph = module_graph()
    todo = [m for mod in RUNTIME_MODULES for m in _with_packages(mod)]
    seen: set[str] = set()
    while todo:
        mod = todo.pop()
        if mod in seen or mod not in graph:
            continue
        seen.add(mod)
        todo.extend(m for dep in graph[mod] for m in _with_packages(dep))
    return seen


def test_the_runtime_modules_reach_no_torch_and_no_model_code():
    assert {layer_of(m) for m in RUNTIME_MODULES} == {"runtime"} and all(is_module(m) for m in RUNTIME_MODULES)
    seen = runtime_reach()
    bad = []
    for mod in sorted(seen):
        path = ROOT.joinpath(*mod.split("."))
        path = path / "__init__.py" if path.is_dir() else path.with_suffix(".py")
        heavy = sorted(m for m in module_level_imports(path) if m.split(".")[0] in HEAVY)
        if heavy:
            bad.append(f"{path.relative_to(ROOT)} imports {heavy} (reached from the runtime modules)")
        if layer_of(mod) in MODEL_CODE and mod != "udga.deploy":  # the package's __init__: a docstring only (below)
            bad.append(f"{mod} ({layer_of(mod)}) is reached from the runtime modules; they import no model code")
    assert not bad, "the torch-free runtime modules reach torch or model code:\n" + "\n".join(bad)
    assert {"udga", "udga.deploy", "udga.deploy.runtime", "udga.data.formats.rig_log", "udga.utils"} <= seen  # reached
    body = ast.parse((PKG / "deploy" / "__init__.py").read_text(encoding="utf-8")).body
    assert all(isinstance(n, ast.Expr) and isinstance(n.value, ast.Constant) for n in body), (
        "udga/deploy/__init__.py runs before every runtime module: it holds its docstring only")


def test_the_runtime_reach_check_catches_a_model_import(tree_copy):
    """A data module the runtime reaches importing the model code is caught, with the chain's end named."""
    records = tree_copy / "data" / "records.py"
    records.write_text(records.read_text(encoding="utf-8") + "\nfrom udga.models import build\n", encoding="utf-8")
    seen = runtime_reach()
    assert "udga.models.build" in seen and "udga.data.records" in seen


def test_the_runtime_imports_numpy_opencv_and_onnxruntime_only():
    stdlib = set(sys.stdlib_module_names) | {"__future__"}
    allowed_udga = {"udga.deploy.rig", "udga.deploy.runtime"}
    for rel in sorted(RUNTIME_ONLY):
        path = ROOT / rel
        tree = ast.parse(path.read_text(encoding="utf-8"))
        mods = [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
        mods += [_absolute(n, path) for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
        other = sorted({m for m in mods if m.split(".")[0] not in stdlib | RUNTIME_THIRD_PARTY and m not in allowed_udga})
        assert not other, f"{rel} imports {other}; it may import only numpy, cv2, onnxruntime, rig.py and runtime.py"
