"""Tests check the project through its public names: no test imports a private name (``_x``) of
bayes_home, inference, models or experiments, or reaches one as ``module._x`` (a test of a
private helper is a test of a detail the next refactor may rename)."""

import ast
import importlib.util
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
PROJECT_PACKAGES = ("bayes_home", "inference", "models", "experiments")


def is_private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def is_project_module(name: str) -> bool:
    if name.split(".")[0] not in PROJECT_PACKAGES:
        return False
    try:
        return importlib.util.find_spec(name) is not None
    except ModuleNotFoundError:
        return False


def private_names(tree: ast.AST) -> list[str]:
    """``module:name`` for each private project name imported, or reached on a project module."""
    modules: set[str] = set()  # local names bound to project modules
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] in PROJECT_PACKAGES:
                    modules.add(alias.asname or alias.name.split(".")[0])
                    found += [alias.name] if any(map(is_private, alias.name.split("."))) else []
        elif isinstance(node, ast.ImportFrom) and node.module:
            if node.module.split(".")[0] not in PROJECT_PACKAGES:
                continue
            if any(map(is_private, node.module.split("."))):
                found.append(node.module)
            for alias in node.names:
                if is_private(alias.name):
                    found.append(f"{node.module}:{alias.name}")
                elif is_project_module(f"{node.module}.{alias.name}"):
                    modules.add(alias.asname or alias.name)
    for node in ast.walk(tree):
        if (
            isinstance(node, ast.Attribute)
            and isinstance(node.value, ast.Name)
            and node.value.id in modules
            and is_private(node.attr)
        ):
            found.append(f"{node.value.id}:{node.attr}")
    return found


TEST_FILES = sorted(path for path in TESTS.rglob("*.py") if path.name != "test_private_names.py")


@pytest.mark.parametrize("path", TEST_FILES, ids=[str(p.relative_to(TESTS)) for p in TEST_FILES])
def test_no_test_reaches_a_private_project_name(path):
    assert private_names(ast.parse(path.read_text())) == []


def test_private_names_are_found_in_each_form():
    code = "\n".join(
        [
            "from bayes_home.home import _move, make_home",
            "import bayes_home.cli.bench as bench",
            "from bayes_home.cli import reproduce",
            "from numpy import _core",  # not the project's
            "bench._training(1, 1)",
            "reproduce._command_line(None)",
            "make_home._fields",  # a function's attribute, not a module's",
        ]
    )
    assert private_names(ast.parse(code)) == [
        "bayes_home.home:_move",
        "bench:_training",
        "reproduce:_command_line",
    ]
