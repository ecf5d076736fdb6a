"""The packages depend one way, and the hot simulation path never reaches numpyro's handlers.

Layers, lowest first: ``models`` ← ``inference`` ← ``bayes_home`` (the library) ←
``experiments`` ← ``bayes_home.cli`` (the command line, which may import everything). Every
``import`` statement of every module counts, also those inside functions (the CLI's lazy
imports), so a lower layer importing a higher one fails here even when the import is deferred.
"""

from __future__ import annotations

import ast
from pathlib import Path
from typing import NamedTuple

import pytest

ROOT = Path(__file__).resolve().parent.parent
LAYERS = ("models", "inference", "bayes_home", "experiments", "bayes_home.cli")  # lowest first
HOT_PATH = (  # and every project module these import
    "bayes_home.home",
    "bayes_home.occupants",
    "bayes_home.policy",
    "bayes_home.poshs",
    "bayes_home.shs",
    "bayes_home.baselines.controller",
    "inference.filter",
)
FORBIDDEN_IN_HOT_PATH = ("numpyro.handlers", "numpyro.infer")  # effect handlers, MCMC


class Import(NamedTuple):
    """``importer`` imports ``imported`` (a dotted module name) at ``line``."""

    importer: str
    imported: str
    line: int


def project_modules(root: Path) -> dict[str, Path]:
    """Dotted name -> file of every module of the layered packages under ``root``."""
    modules = {}
    for package in {layer.split(".")[0] for layer in LAYERS}:
        for path in sorted((root / package).rglob("*.py")):
            parts = path.relative_to(root).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            modules[name] = path
    return modules


def _referenced(node: ast.AST, module: str, is_package: bool) -> list[str]:
    """The dotted names an ``import``/``from … import`` node (or a ``numpyro.x`` attribute)
    refers to: for ``from a import b`` both ``a`` and ``a.b`` (``b`` may be a submodule)."""
    if isinstance(node, ast.Import):
        return [alias.name for alias in node.names]
    if isinstance(node, ast.ImportFrom):
        base = node.module or ""
        if node.level:  # relative import: resolve against the importing module's package
            package = module.split(".") if is_package else module.split(".")[:-1]
            anchor = package[: len(package) - (node.level - 1)]
            base = ".".join([*anchor, base] if base else anchor)
        names = [f"{base}.{alias.name}" if base else alias.name for alias in node.names]
        return [base, *names] if base else names
    if (
        isinstance(node, ast.Attribute)
        and isinstance(node.value, ast.Name)
        and node.value.id == "numpyro"
    ):
        return [f"numpyro.{node.attr}"]  # e.g. numpyro.handlers.seed(…) without an import
    return []


def module_imports(root: Path) -> list[Import]:
    """Every import of every project module, including those inside functions."""
    found = []
    for module, path in project_modules(root).items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for node in ast.walk(tree):
            for name in _referenced(node, module, path.name == "__init__.py"):
                found.append(Import(module, name, getattr(node, "lineno", 0)))
    return found


def layer_of(module: str) -> int | None:
    """Index in ``LAYERS`` of the most specific layer holding ``module`` (None: not ours)."""
    matches = [
        i for i, layer in enumerate(LAYERS) if module == layer or module.startswith(layer + ".")
    ]
    return max(matches, key=lambda i: len(LAYERS[i]), default=None)


def layer_violations(root: Path) -> list[str]:
    """One line per import statement of a higher layer by a lower one (naming the shortest
    imported name of the highest layer: the module, not the name taken from it)."""
    worst: dict[tuple[str, int], tuple[int, int, str]] = {}  # (importer, line) -> its worst
    for importer, imported, line in module_imports(root):
        low, high = layer_of(importer), layer_of(imported)
        if low is not None and high is not None and high > low:
            candidate = (high, -len(imported), imported)
            worst[importer, line] = max(worst.get((importer, line), candidate), candidate)
    return [
        f"{importer} (layer {LAYERS[layer_of(importer)]}) imports {imported} "
        f"(layer {LAYERS[high]}), line {line}"
        for (importer, line), (high, _, imported) in sorted(worst.items())
    ]


def _with_parents(name: str, modules: dict[str, Path]) -> list[str]:
    """The project modules an import of ``name`` executes: each parent package, then itself."""
    parts = name.split(".")
    return [m for m in (".".join(parts[:i]) for i in range(1, len(parts) + 1)) if m in modules]


def hot_path_violations(root: Path, hot_path=HOT_PATH) -> list[str]:
    """Imports of numpyro's handlers or inference machinery by the hot modules or by anything
    of the project they import (followed transitively, package ``__init__`` files included)."""
    modules = project_modules(root)
    imports: dict[str, list[Import]] = {}
    for found in module_imports(root):
        imports.setdefault(found.importer, []).append(found)
    violations: dict[str, None] = {}  # ordered, without repeats
    for start in hot_path:
        if start not in modules:
            continue  # a synthetic tree without it; the project's are checked to exist
        seen, stack = set(), _with_parents(start, modules)
        while stack:
            module = stack.pop()
            if module in seen:
                continue
            seen.add(module)
            for _, imported, line in imports.get(module, []):
                for forbidden in FORBIDDEN_IN_HOT_PATH:
                    if imported == forbidden or imported.startswith(forbidden + "."):
                        violations[f"{start} reaches {forbidden} via {module}, line {line}"] = None
                stack.extend(_with_parents(imported, modules))
    return list(violations)


# -- the project --------------------------------------------------------------------------------


def test_every_layered_package_is_found():
    modules = project_modules(ROOT)
    for layer in LAYERS:
        assert layer in modules, layer
    for module in HOT_PATH:
        assert module in modules, f"{module}: listed as hot path, not found"


def test_no_package_imports_a_higher_layer():
    assert layer_violations(ROOT) == []


def test_the_hot_simulation_path_never_imports_numpyro_handlers_or_infer():
    assert hot_path_violations(ROOT) == []


# -- the checker on a synthetic tree ------------------------------------------------------------


def _tree(root: Path, files: dict[str, str]) -> Path:
    for relative, text in files.items():
        path = root / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    for package in ("models", "inference", "bayes_home", "bayes_home/cli", "experiments"):
        (root / package).mkdir(parents=True, exist_ok=True)
        (root / package / "__init__.py").touch()
    return root


def test_a_clean_synthetic_tree_passes(tmp_path):
    root = _tree(
        tmp_path,
        {
            "models/m.py": "import numpyro\nimport numpyro.distributions as dist\n",
            "inference/filter.py": "from models import m\n",
            "inference/mcmc.py": "from numpyro.infer import MCMC\n",
            "bayes_home/home.py": "from inference import filter\nfrom . import other\n",
            "bayes_home/other.py": "import models.m\n",
            "experiments/e.py": "from bayes_home.home import x\n",
            "bayes_home/cli/run.py": "def run():\n    from experiments import e\n",
        },
    )
    assert layer_violations(root) == []
    assert hot_path_violations(root) == []


@pytest.mark.parametrize(
    ("relative", "text", "expected"),
    [
        ("models/m.py", "import inference\n", "models.m (layer models) imports inference"),
        ("inference/f.py", "from bayes_home import home\n", "imports bayes_home"),
        ("bayes_home/home.py", "def f():\n    import experiments.e\n", "imports experiments.e"),
        ("bayes_home/x.py", "from bayes_home.cli import main\n", "imports bayes_home.cli (layer"),
        ("bayes_home/y.py", "from bayes_home import cli\n", "imports bayes_home.cli"),
        ("bayes_home/sub/z.py", "from ...experiments import e\n", "imports experiments (layer"),
        ("experiments/e.py", "from .. import bayes_home\nimport bayes_home.cli.run\n", "cli.run"),
    ],
)
def test_a_lower_layer_importing_a_higher_one_is_reported(tmp_path, relative, text, expected):
    root = _tree(tmp_path, {relative: text})
    violations = layer_violations(root)
    assert len(violations) == 1 and expected in violations[0], violations


@pytest.mark.parametrize(
    "text",
    [
        "import numpyro.handlers\n",
        "from numpyro.infer import MCMC\n",
        "from numpyro import handlers\n",
        "import numpyro\n\ndef f(m):\n    return numpyro.handlers.seed(m, 0)\n",
        "def f():\n    from inference import mcmc\n",  # transitively, through the project
    ],
)
def test_the_hot_path_reaching_numpyro_handlers_is_reported(tmp_path, text):
    root = _tree(
        tmp_path,
        {"bayes_home/poshs.py": text, "inference/mcmc.py": "from numpyro.infer import MCMC\n"},
    )
    violations = hot_path_violations(root)
    assert violations and all(v.startswith("bayes_home.poshs reaches numpyro.") for v in violations)


def test_a_package_init_on_the_way_counts(tmp_path):
    root = _tree(
        tmp_path,
        {
            "inference/__init__.py": "from inference.mcmc import MCMC\n",
            "inference/mcmc.py": "from numpyro.infer import MCMC\n",
            "inference/filter.py": "import jax\n",
        },
    )
    assert hot_path_violations(root) == [
        "inference.filter reaches numpyro.infer via inference.mcmc, line 1"
    ]
