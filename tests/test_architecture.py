"""The layers of docs/architecture.md, checked on the source: imports run one way, and the light stages
never load torch."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest
from repo_paths import REPO

ALLOWED = {
    "benchmark.common": {"benchmark.common"},
    "benchmark.tasks": {"benchmark.common", "benchmark.tasks"},
    "benchmark.data": {"benchmark.common", "benchmark.tasks", "benchmark.data"},
    "benchmark.learning": {"benchmark.common", "benchmark.tasks", "benchmark.data", "benchmark.learning"},
    # The analysis reads files: the store's manifest reader is its one use of the data layer.
    "benchmark.analysis": {"benchmark.common", "benchmark.tasks", "benchmark.data", "benchmark.analysis"},
    # The synthetic testbed trains encoders (learning) and scores their codes (analysis); it reads no files.
    "benchmark.testbed": {"benchmark.common", "benchmark.learning", "benchmark.analysis", "benchmark.testbed"},
    "benchmark.pipeline": {"benchmark.common", "benchmark.tasks", "benchmark.data", "benchmark.learning",
                           "benchmark.analysis", "benchmark.testbed", "benchmark.pipeline"},
    # The cost model times the pipeline's units and reads its profiles; the studies run the pipeline's runs and
    # may cost their levers with the cost model; the command line dispatches to all three.
    "benchmark.cost": {"benchmark.common", "benchmark.tasks", "benchmark.data", "benchmark.learning",
                       "benchmark.analysis", "benchmark.testbed", "benchmark.pipeline", "benchmark.cost"},
    "benchmark.studies": {"benchmark.common", "benchmark.tasks", "benchmark.data", "benchmark.learning",
                          "benchmark.analysis", "benchmark.testbed", "benchmark.pipeline", "benchmark.cost",
                          "benchmark.studies"},
    "benchmark.cli": {"benchmark"},
    "catal": {"benchmark.common", "benchmark.learning", "catal"},
    "baselines": {"benchmark.common", "benchmark.learning", "baselines"},
}
"""What each package may import (prefixes). `benchmark.pipeline` sits on the harness, the cost model and the
studies sit on the pipeline, and `benchmark.cli` on top may import all of it; no part of ``benchmark`` imports
``catal`` or ``baselines``: the registry names them by import path."""


def _modules() -> dict[str, Path]:
    found = {}
    for root in ("benchmark", "catal", "baselines"):
        for path in sorted((REPO / root).rglob("*.py")):
            parts = path.relative_to(REPO).with_suffix("").parts
            found[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return found


def _is_type_checking(node: ast.If) -> bool:
    return isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING"


def _imports(path: Path, top_level_only: bool = False) -> list[tuple[str, int]]:
    """(module, line) of every import in ``path``, except those under ``if TYPE_CHECKING:``."""
    found: list[tuple[str, int]] = []

    def visit(node: ast.AST, top: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _is_type_checking(child):
                continue
            if isinstance(child, ast.Import):
                found.extend((alias.name, child.lineno) for alias in child.names)
            elif isinstance(child, ast.ImportFrom) and child.module and child.level == 0:
                found.append((child.module, child.lineno))
                found.extend((f"{child.module}.{alias.name}", child.lineno) for alias in child.names)
            nested = isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef))
            if not (top_level_only and nested):
                visit(child, top and not nested)

    visit(ast.parse(path.read_text(encoding="utf-8")), True)
    return found


def _package(module: str) -> str:
    parts = module.split(".")
    return ".".join(parts[:2]) if parts[0] == "benchmark" else parts[0]


MODULES = _modules()


def _may_import(package: str, target: str) -> bool:
    return target in {"benchmark", "benchmark.__init__"} or any(
        target == a or target.startswith(a + ".") or a == "benchmark" and target.startswith("benchmark")
        for a in ALLOWED[package])


@pytest.mark.parametrize("module", sorted(m for m in MODULES if _package(m) in ALLOWED))
def test_imports_follow_the_layers(module):
    package = _package(module)
    for imported, line in _imports(MODULES[module]):
        if imported.split(".")[0] not in {"benchmark", "catal", "baselines"}:
            continue
        target = _package(imported)
        where = f"{MODULES[module].relative_to(REPO)}:{line}"
        assert not (package.startswith("benchmark") and target in {"catal", "baselines"}), \
            f"{where} imports {imported}: the harness names methods by import path (registry), never imports them"
        assert _may_import(package, target), \
            f"{where} imports {imported}, but {package} may import only {sorted(ALLOWED[package])}"


@pytest.mark.parametrize("module", sorted(m for m in MODULES if _package(m) == "benchmark.analysis"))
def test_the_analysis_never_imports_torch(module):
    for imported, line in _imports(MODULES[module]):
        assert imported.split(".")[0] != "torch", f"{MODULES[module].relative_to(REPO)}:{line} imports torch"


def test_no_import_cycle_between_modules():
    """Top-level imports (those run when a module loads) form no cycle."""
    graph = {m: sorted({i for i, _ in _imports(p, top_level_only=True) if i in MODULES and i != m})
             for m, p in MODULES.items()}
    state: dict[str, int] = {}

    def visit(node: str, path: list[str]) -> None:
        state[node] = 1
        for nxt in graph[node]:
            if state.get(nxt) == 1:
                pytest.fail("import cycle: " + " -> ".join([*path[path.index(nxt):], nxt]))
            if nxt not in state:
                visit(nxt, [*path, nxt])
        state[node] = 2

    for module in graph:
        if module not in state:
            visit(module, [module])


def test_light_commands_load_no_torch():
    """The CLI, params.yaml and every analysis module load without torch (each light stage is one such
    process: tasks, aggregate, tables, statistics, disentanglement, figures 2, 3, 5, 6, report), and every
    method's source files are found without it (the always-run method-sources stage)."""
    analysis = sorted(m for m in MODULES if _package(m) == "benchmark.analysis")
    code = ("import sys\n"
            "import benchmark.cli\n"
            f"for name in {analysis!r}: __import__(name)\n"
            "from benchmark.pipeline.config import load_params\n"
            "from benchmark.learning.registry import METHODS\n"
            "from benchmark.pipeline.method_sources import method_sources_record\n"
            f"load_params({str(REPO / 'params.yaml')!r})\n"
            "assert [s.label for s in METHODS.values()]\n"
            "assert all(r['files'] for r in method_sources_record(list(METHODS)).values())\n"
            "loaded = sorted(m for m in sys.modules if m == 'torch' or m.startswith('torch.'))\n"
            "print(','.join(loaded))\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, check=True)
    assert result.stdout.strip() == "", f"torch modules loaded: {result.stdout.strip()[:200]}"


@pytest.mark.parametrize("module", sorted(m for m in MODULES if _package(m) == "benchmark.testbed"))
def test_the_testbed_reads_and_writes_no_files(module):
    """The testbed computes; its commands (`benchmark.pipeline.commands.testbed`) own the files."""
    tree = ast.parse(MODULES[module].read_text(encoding="utf-8"))
    for imported, line in _imports(MODULES[module]):
        assert not imported.startswith(("benchmark.common.io", "benchmark.common.run_files",
                                        "benchmark.tasks.manifest")), f"{module}:{line} imports {imported}"
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            name = node.func.attr if isinstance(node.func, ast.Attribute) else getattr(node.func, "id", "")
            assert name not in {"open", "read_csv", "to_csv", "read_text", "write_text", "save", "load"}, \
                f"{module}:{node.lineno} calls {name}"


def test_the_command_line_module_only_dispatches():
    """Every command lives in its layer's command module (`benchmark.pipeline.commands.*`,
    `benchmark.studies.commands.*`, `benchmark.cost.commands`), not in cli.py, and every one is registered."""
    tree = ast.parse(MODULES["benchmark.cli"].read_text(encoding="utf-8"))
    functions = sorted(node.name for node in tree.body if isinstance(node, ast.FunctionDef))
    assert {"build_parser", "main"} <= set(functions), functions
    assert not [f for f in functions if f.startswith("cmd_")], f"commands defined in cli.py: {functions}"
    assert len(MODULES["benchmark.cli"].read_text(encoding="utf-8").splitlines()) < 200
    groups = sorted([m for m in MODULES if m.startswith(("benchmark.pipeline.commands.", "benchmark.studies.commands."))
                     and m.rsplit(".", 1)[1] != "common"] + ["benchmark.cost.commands"])
    from benchmark.cli import GROUPS
    assert sorted(g.__name__ for g in GROUPS) == groups, "a command module is not registered"


def test_the_pipeline_never_imports_the_cost_model_or_the_studies():
    """`dvc repro` runs the pipeline alone: a stage must not depend on a study or the cost model (their code is
    not among the stages' deps)."""
    for module, path in MODULES.items():
        if _package(module) != "benchmark.pipeline":
            continue
        for imported, line in _imports(path):
            assert not imported.startswith(("benchmark.cost", "benchmark.studies", "benchmark.cli")), \
                f"{path.relative_to(REPO)}:{line} imports {imported}"


def test_no_module_is_too_long_to_read_in_one_sitting():
    """A module holds one responsibility; past about 600 lines it holds several (docs/architecture.md, "Style")."""
    long = {str(path.relative_to(REPO)): n for path in MODULES.values()
            if (n := len(path.read_text(encoding="utf-8").splitlines())) > 620}
    assert not long, f"modules over 620 lines: {long}"
