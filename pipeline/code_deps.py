"""The project modules a module imports, directly or not: the code deps of a stage.

Imports are read from the source (every ``import`` and ``from ... import`` statement, at any
depth of the module), so nothing is imported here. A module's package ``__init__`` files
count too: Python runs them on the way in. ``from package import name`` counts the
submodule ``package.name`` when there is one, and a package that discovers its subpackages
(``pkgutil.iter_modules``) imports each of them. Only modules of the project's top-level
packages are followed.

:func:`covering` turns a set of files into the shortest list of files and folders that
covers exactly them (a folder whose every ``.py`` file is in the set stands for them), the
form ``dvc.yaml`` lists deps in.
"""

from __future__ import annotations

import ast
from functools import cache
from pathlib import Path

from pipeline.worker_probe import PROJECT_PACKAGES


def module_file(root: Path, module: str) -> Path | None:
    """The source file of ``module`` under ``root`` (a package's ``__init__.py``), or None."""
    base = root.joinpath(*module.split("."))
    for candidate in (base.with_suffix(".py"), base / "__init__.py"):
        if candidate.is_file():
            return candidate
    return None


def _imported_names(path: Path, module: str) -> set[str]:
    """Dotted names ``path`` (the source of ``module``) imports, as written (absolute)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: from the module's own package upwards
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1])
                source = f"{base}.{node.module}" if node.module else base
            else:
                source = node.module or ""
            names.add(source)
            names.update(f"{source}.{alias.name}" for alias in node.names)
    return names


def _discovered(path: Path, module: str) -> set[str]:
    """The subpackages a package imports by discovery (its ``__init__`` walks its own path with
    ``pkgutil.iter_modules``, as :mod:`stages.tasks` does), which no import statement names."""
    if path.name != "__init__.py" or "pkgutil.iter_modules" not in path.read_text():
        return set()
    return {f"{module}.{sub.name}" for sub in sorted(path.parent.iterdir()) if (sub / "__init__.py").is_file()}


@cache
def _direct(root: Path, module: str) -> frozenset[str]:
    """Project modules that ``module`` imports directly, with their parent packages."""
    path = module_file(root, module)
    if path is None:
        return frozenset()
    found: set[str] = set()
    for name in _imported_names(path, module) | _discovered(path, module):
        if name.split(".")[0] not in PROJECT_PACKAGES:
            continue
        parts = name.split(".")
        for i in range(1, len(parts) + 1):  # the parents first: their __init__ runs on the way in
            prefix = ".".join(parts[:i])
            if module_file(root, prefix) is not None:
                found.add(prefix)
    return frozenset(found)


def closure(root: Path, module: str) -> set[str]:
    """``module`` and every project module it imports, directly or not (dotted names)."""
    root = Path(root).resolve()
    parts = module.split(".")
    todo = [".".join(parts[:i]) for i in range(1, len(parts) + 1)]
    seen: set[str] = set()
    while todo:
        name = todo.pop()
        if name in seen or module_file(root, name) is None:
            continue
        seen.add(name)
        todo.extend(_direct(root, name) - seen)
    return seen


def closure_files(root: Path, module: str) -> set[Path]:
    """The source files of :func:`closure`, relative to ``root``."""
    root = Path(root).resolve()
    return {module_file(root, name).relative_to(root) for name in closure(root, module)}


def covering(root: Path, files: set[Path], whole: tuple[str, ...] = ()) -> list[str]:
    """The fewest files and folders (relative to ``root``, sorted) that cover exactly ``files``,
    and the folders of ``whole`` that hold any of them.

    A folder stands for its files when every ``.py`` file in it and below it is in ``files``.
    """
    root = Path(root).resolve()
    files = {Path(f) for f in files}
    chosen_whole = {Path(w) for w in whole if any(Path(w) in f.parents for f in files)}
    files = {f for f in files if not any(w in f.parents for w in chosen_whole)}

    def complete(folder: Path) -> bool:
        sources = [p.relative_to(root) for p in (root / folder).rglob("*.py")]
        return bool(sources) and all(s in files for s in sources)

    chosen: set[Path] = set()
    for file in files:
        best = file
        for parent in file.parents:
            if parent == Path("."):
                break
            if complete(parent):
                best = parent
        chosen.add(best)
    return sorted(str(p) for p in chosen | chosen_whole)
