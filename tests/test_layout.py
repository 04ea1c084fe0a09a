"""The layout: imports only go down, no import cycles or deferred project imports, registries that
refuse a duplicate, a README layout and an ``outcome list`` that match the tree."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

from pipeline.code_deps import PROJECT_PACKAGES, module_file
from pipeline.registry import Registry
from pipeline.stage import DvcStage, StageSpec, catalogue
from stages import catalogue as stage_catalogue
from tests.conftest import REPO

LIBRARIES = ("stages.depth", "stages.stiction", "stages.models")
ACTIONS = "stages.actions"  # the corrective-action primitives: above the tasks (they act on tasks' scenes), below the families
FAMILIES = tuple(f.__name__ for f in stage_catalogue.FAMILIES)
# What each layer may import besides itself, bottom to top.
BELOW = {
    "schemas": (),
    "pipeline": ("schemas",),
    "library": ("pipeline", "schemas"),
    "stages.tasks": (*LIBRARIES, "pipeline", "schemas"),
    ACTIONS: ("stages.tasks", *LIBRARIES, "pipeline", "schemas"),
    "family": (ACTIONS, "stages.tasks", *LIBRARIES, "pipeline", "schemas"),
    "stages": (*FAMILIES, ACTIONS, "stages.tasks", *LIBRARIES, "pipeline", "schemas"),
    "cli": ("cli", "stages", "pipeline", "schemas"),
}


def _modules() -> dict[str, Path]:
    found = {}
    for package in PROJECT_PACKAGES:
        for path in sorted((REPO / package).rglob("*.py")):
            parts = path.relative_to(REPO).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            found[name] = path
    return found


MODULES = _modules()


def _unit(module: str) -> tuple[str, str]:
    """(layer, the package a module may import freely within) of a project module."""
    for prefix in (*LIBRARIES, *FAMILIES, ACTIONS, "stages.tasks"):
        if module == prefix or module.startswith(prefix + "."):
            layer = "library" if prefix in LIBRARIES else "family" if prefix in FAMILIES else prefix
            return layer, prefix
    top = module.split(".")[0]
    return ("stages" if top == "stages" else top), top


def _imports(path: Path) -> list[tuple[str, ast.stmt, bool]]:
    """(project module or name imported, the statement, whether it sits inside a function)."""
    tree = ast.parse(path.read_text())
    found = []

    def visit(node: ast.AST, in_function: bool) -> None:
        for child in ast.iter_child_nodes(node):
            inner = in_function or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef))
            if isinstance(child, ast.Import):
                found.extend((a.name, child, in_function) for a in child.names)
            elif isinstance(child, ast.ImportFrom) and child.module:
                found.append((child.module, child, in_function))
            visit(child, inner)

    visit(tree, False)
    return [(name, node, local) for name, node, local in found if name.split(".")[0] in PROJECT_PACKAGES]


def _allowed(importer: str, imported: str) -> bool:
    layer, own = _unit(importer)
    if imported == own or imported.startswith(own + "."):
        return True
    return any(imported == b or imported.startswith(b + ".") for b in BELOW[layer])


def test_imports_only_go_down():
    wrong = [f"{importer} imports {imported}" for importer, path in MODULES.items()
             for imported, _, _ in _imports(path) if not _allowed(importer, imported)]
    assert not wrong, "\n".join(wrong)


def _edges(path: Path) -> set[str]:
    """The modules a file imports: ``from P import a`` is module ``P.a`` when there is one, else ``P``
    (a package's ``__init__`` running on the way to a submodule is not an edge)."""
    edges = set()
    for name, node, _ in _imports(path):
        if isinstance(node, ast.ImportFrom):
            subs = {f"{name}.{a.name}" for a in node.names} & MODULES.keys()
            edges |= subs if subs else {name}
        else:
            edges.add(name)
    return edges & MODULES.keys()


def test_no_import_cycle():
    graph = {m: _edges(p) for m, p in MODULES.items()}
    state: dict[str, int] = {}

    def visit(module: str, trail: list[str]) -> None:
        state[module] = 1
        for child in sorted(graph[module] - {module}):
            if state.get(child) == 1:
                raise AssertionError("import cycle: " + " -> ".join([*trail[trail.index(child):], child]))
            if child not in state:
                visit(child, [*trail, child])
        state[module] = 2

    for module in sorted(graph):
        if module not in state:
            visit(module, [module])


def test_no_deferred_or_guarded_project_import():
    """A project import inside a function, under TYPE_CHECKING or behind a module __getattr__
    hides the layout; only the CLI's dispatcher defers its commands' imports (startup time)."""
    offenders = []
    for module, path in MODULES.items():
        text = path.read_text()
        if "TYPE_CHECKING" in text or re.search(r"^def __getattr__", text, re.M):
            offenders.append(f"{module}: TYPE_CHECKING or a module __getattr__")
        if module != "cli.main":
            offenders += [f"{module}: imports {name} inside a function" for name, _, local in _imports(path) if local]
    assert not offenders, "\n".join(offenders)


def test_running_a_stage_loads_no_heavy_library_before_the_stage_needs_it():
    """``outcome run``'s own imports (the catalogue, every params section and task) leave torch,
    Open3D and scikit-learn to the stages that use them: some 50 stage processes pay for them."""
    code = "import sys, cli.run; print(sorted(m for m in ('torch', 'open3d', 'sklearn') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_every_registry_rejects_a_duplicate_name():
    from stages.actions import PRIMITIVES
    from stages.models.zoo import MODELS
    from stages.tasks import TASKS

    for registry in (TASKS, MODELS, PRIMITIVES, stage_catalogue.STAGES):
        name = registry.names()[0]
        with pytest.raises(ValueError, match="already registered"):
            registry.add(name, registry.get(name))
    spec = stage_catalogue.STAGES.get("modes")
    with pytest.raises(ValueError, match="already registered"):
        catalogue([spec, StageSpec("modes", "again", "stages.modes.discovery:run")])
    with pytest.raises(ValueError, match="owned by stages 'modes' and 'other'"):
        catalogue([spec, StageSpec("other", "another owner", "stages.modes.discovery:run", section=spec.section)])
    with pytest.raises(ValueError, match="either over"):
        DvcStage(over="placement", task="piles")
    assert isinstance(TASKS, Registry) and isinstance(MODELS, Registry)


def test_every_stage_lives_in_its_family_and_loads():
    for family in stage_catalogue.FAMILIES:
        for spec in family.STAGES:
            assert spec.module.startswith(family.__name__ + "."), (spec.name, spec.module)
            assert module_file(REPO, spec.module) is not None, spec.module
            assert callable(spec.load())


def test_outcome_list_names_each_stage_task_and_model_with_its_module(outcome, capsys, monkeypatch):
    from stages.models.zoo import MODELS
    from stages.tasks import TASKS

    monkeypatch.setenv("COLUMNS", "250")  # one row a line
    assert outcome("list") == 0
    text = capsys.readouterr().out
    for spec in stage_catalogue.SPECS:
        assert re.search(rf"stage\s+│\s+{spec.name}\s+│\s+{re.escape(spec.module)}", text), spec.name
    for name in TASKS:
        module = TASKS.get(name).simulate_episode.__module__
        assert module.startswith("stages.tasks.") and name in text and module in text
    for name in MODELS:
        assert MODELS.get(name).builder.__module__ in text


def _layout_paths(block: str) -> set[str]:
    """The paths a layout block names: ``top/`` entries, ``  sub/`` entries under the last top one,
    and the ``name/`` folders an entry's text lists (under that entry)."""
    named: set[str] = set()
    top = entry = ""
    for line in block.splitlines():
        if not line.strip():
            continue
        first = line.split()[0]
        indent = len(line) - len(line.lstrip())
        if indent == 0:
            top = entry = first.rstrip("/")
            named.update(p.rstrip("/") for p in line.split("  ")[0].split())  # "datasets/ models/ reports/"
        elif indent <= 2 and first.endswith("/"):
            entry = f"{top}/{first.rstrip('/')}"
            named.add(entry)
        rest = line.split(None, 1)[1] if indent <= 2 and first.endswith("/") and len(line.split()) > 1 else line
        named.update(f"{entry}/{folder}" for folder in re.findall(r"(?<![\w/.])(\w+)/(?=[,\s]|$)", rest)
                     if entry.startswith("stages/"))
    return named


def test_the_readme_layout_is_the_tree():
    """Every path the README's layout section names exists, and every package of the project is named."""
    readme = (REPO / "README.md").read_text()
    section = readme.split("## Layout", 1)[1].split("\n## ", 1)[0]
    named = _layout_paths(section.split("```", 2)[1])
    for path in named - {"datasets", "models", "reports"}:  # what the pipeline and the report write
        assert (REPO / path).exists(), f"README layout names {path}, which is not in the tree"
    packages = {str(p.parent.relative_to(REPO)) for top in PROJECT_PACKAGES for p in (REPO / top).rglob("__init__.py")}
    unnamed = sorted(p for p in packages if p not in named)
    assert not unnamed, f"packages the README layout does not name: {unnamed}"


@pytest.mark.parametrize("module", ["stages.placement.simulate", "stages.modes.labels"])
def test_a_modules_code_deps_are_what_importing_it_loads(module):
    """The code deps found by reading the source (the discovered task packages included) are
    the project files a fresh interpreter loads when it imports the stage's module."""
    from pipeline.code_deps import closure_files

    code = (f"import sys, {module}; print('\\n'.join(sorted(m.__file__ for m in list(sys.modules.values()) "
            f"if getattr(m, '__file__', None) and m.__name__.split('.')[0] in {PROJECT_PACKAGES!r})))")
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True).stdout
    loaded = {Path(line).resolve().relative_to(REPO) for line in out.split()}
    assert loaded == closure_files(REPO, module)
