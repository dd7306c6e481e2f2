"""Which source files make a method what it is, and their sha256: part of each run's identity.

A run is redone when the code it depends on changes, and only then. That code is the harness's shared
training code plus the method's own files. A method's own files are the module that defines it and, followed
through their imports, every module of the same top-level package (``catal.method`` brings ``catal.hsic``,
``catal.intervention``, ...; ``baselines.csro`` brings ``baselines.focal``; a plug-in its own package). A
method defined inside ``benchmark`` brings only its own file, because the harness is hashed as shared code.
So adding or changing one method retrains that method alone.
"""

from __future__ import annotations

import ast
import hashlib
import importlib.machinery
import importlib.util
from collections.abc import Iterable
from pathlib import Path


def _module_file(name: str) -> Path | None:
    """The source file of module ``name``, or None where ``name`` is no module (``from pkg.mod import Class``
    gives ``pkg.mod.Class``). Found without running any of it: `importlib.util.find_spec` of a dotted name
    imports its parent packages, and a method's modules import torch, which the ``method-sources`` stage never
    needs. The top-level package is found by the import system's own finders (an editable install included),
    each level below it in its parent's search locations, as importing it would."""
    top, *rest = name.split(".")
    try:
        spec = importlib.util.find_spec(top)
        for depth in range(len(rest)):
            if spec is None or spec.submodule_search_locations is None:  # a module has no submodules
                return None
            spec = importlib.machinery.PathFinder.find_spec(".".join([top, *rest[:depth + 1]]),
                                                            spec.submodule_search_locations)
    except (ImportError, ValueError):
        return None
    if spec is None or spec.origin is None or not spec.origin.endswith(".py"):
        return None
    return Path(spec.origin).resolve()


def _imported_modules(path: Path, package: str | None) -> set[str]:
    """Absolute names of the modules ``path`` imports (relative imports resolved against ``package``)."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level and package:
                parent = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                base = f"{parent}.{base}" if base else parent
            names.add(base)
            names.update(f"{base}.{alias.name}" for alias in node.names)  # `from pkg import module`
    return names


def method_source_files(module: str) -> list[Path]:
    """``module``'s file and the files of every module of its top-level package that it imports,
    transitively, sorted (see the module docstring; ``benchmark`` modules bring only themselves)."""
    top = module.split(".")[0]
    found: dict[str, Path] = {}
    pending = [module]
    while pending:
        name = pending.pop()
        if name in found:
            continue
        path = _module_file(name)
        if path is None:
            continue
        found[name] = path
        if top == "benchmark":
            break
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        pending.extend(n for n in _imported_modules(path, package) if n.split(".")[0] == top and n not in found)
    return sorted(set(found.values()))


def files_digest(files: Iterable[Path], root: Path | None = None) -> str:
    """sha256 over the files' names (relative to ``root`` when under it) and bytes, in sorted order."""
    digest = hashlib.sha256()
    for file in sorted(files):
        name = file.relative_to(root) if root is not None and file.is_relative_to(root) else Path(file.name)
        digest.update(name.as_posix().encode() + b"\0" + file.read_bytes())
    return digest.hexdigest()
