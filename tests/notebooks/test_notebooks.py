"""The teaching notebooks: each runs top to bottom with the small settings of ``small.toml``
(marker ``notebook``: ``pytest -m "not notebook"`` skips them), shows its figures inline, and
keeps the course's conventions (what the reader learns first, one parameters cell, exercises with
folded, executed solutions, the public API only)."""

import ast
import importlib.util
import tomllib
from pathlib import Path

import pytest

NOTEBOOK_FOLDER = Path(__file__).resolve().parents[2] / "notebooks"
SPEC = importlib.util.spec_from_file_location("execute", NOTEBOOK_FOLDER / "execute.py")
execute = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(execute)

SOURCES = execute.notebook_sources()
IDS = [path.stem for path in SOURCES]
PROJECT_PACKAGES = {"bayes_home", "inference", "models", "experiments"}


def test_the_course_has_its_six_notebooks():
    assert [name[:3] for name in IDS] == [f"{i:02d}_" for i in range(1, 7)]


@pytest.mark.notebook
@pytest.mark.parametrize("source", SOURCES, ids=IDS)
def test_notebook_runs_top_to_bottom(source, tmp_path):
    notebook, seconds = execute.execute(source, execute.small_settings(source))
    print(f"{source.stem}: {seconds:.1f} s")
    outputs = [output for cell in notebook.cells for output in cell.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    figures = [o for o in outputs if "image/png" in o.get("data", {})]
    assert figures, "a notebook shows its figures inline"
    written = execute.write_executed(notebook, source, tmp_path)
    assert execute.read_notebook(written).cells[0].source == notebook.cells[0].source


def cells_of(source: Path):
    return execute.read_notebook(source).cells


@pytest.mark.parametrize("source", SOURCES, ids=IDS)
def test_notebook_opens_with_what_the_reader_learns(source):
    first = cells_of(source)[0]
    assert first.cell_type == "markdown" and first.source.startswith("# ")
    assert "learn" in first.source.lower()


@pytest.mark.parametrize("source", SOURCES, ids=IDS)
def test_notebook_ends_with_exercises_and_folded_solutions(source):
    cells = cells_of(source)
    headings = [
        i for i, c in enumerate(cells) if c.cell_type == "markdown" and "Exercises" in c.source
    ]
    assert headings, "an Exercises section"
    after = cells[headings[-1] :]
    solutions = [c for c in after if "solution" in c.get("metadata", {}).get("tags", [])]
    assert 2 <= len(solutions) <= 6
    for cell in solutions:  # executed with the rest, folded on opening
        assert cell.cell_type == "code"
        assert cell.metadata.get("jupyter", {}).get("source_hidden") is True


@pytest.mark.parametrize("source", SOURCES, ids=IDS)
def test_small_settings_are_the_notebooks_own_parameters(source):
    _, names = execute.parameter_names(execute.read_notebook(source))
    assert names, "the parameters cell assigns the notebook's settings"
    assert set(execute.small_settings(source)) <= names


def private_uses(tree: ast.AST) -> list[str]:
    """Private names of the project a notebook reaches: imported from it, or attributes."""
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            parts = node.module.split(".")
            if parts[0] in PROJECT_PACKAGES:
                found += [node.module] if any(p.startswith("_") for p in parts) else []
                found += [a.name for a in node.names if a.name.startswith("_")]
        elif isinstance(node, ast.Import):
            found += [
                a.name for a in node.names if any(p.startswith("_") for p in a.name.split("."))
            ]
        elif isinstance(node, ast.Attribute):
            private = node.attr.startswith("_") and not node.attr.startswith("__")
            # NamedTuple's public methods (_replace, _asdict, _fields) are spelt with one underscore
            if private and node.attr not in {"_replace", "_asdict", "_fields", "_make"}:
                found.append(node.attr)
    return found


@pytest.mark.parametrize("source", SOURCES, ids=IDS)
def test_notebook_uses_the_public_api_only(source):
    assert private_uses(ast.parse(source.read_text())) == []


def test_private_uses_finds_each_kind():
    code = (
        "from bayes_home.home import _move\nimport bayes_home._x\nx = poshs._act\ny = t._replace()"
    )
    assert private_uses(ast.parse(code)) == ["_move", "bayes_home._x", "_act"]


def test_a_setting_the_notebook_does_not_have_is_refused():
    notebook = execute.read_notebook(SOURCES[0])
    with pytest.raises(
        ValueError, match="'NO_SUCH_SETTING' is not assigned in the parameters cell"
    ):
        execute.with_settings(notebook, {"NO_SUCH_SETTING": 1})


def test_settings_go_in_a_cell_after_the_parameters_cell():
    notebook = execute.read_notebook(SOURCES[0])
    index, names = execute.parameter_names(notebook)
    name = sorted(names)[0]
    changed = execute.with_settings(notebook, {name: 7})
    assert changed.cells[index + 1].source.splitlines()[1] == f"{name} = 7"
    assert changed.cells[index + 1].metadata["tags"] == ["injected-parameters"]


def test_small_toml_names_only_notebooks_that_exist():
    with execute.SMALL_SETTINGS.open("rb") as handle:
        assert set(tomllib.load(handle)) <= set(IDS)


def test_unknown_notebook_name_lists_the_notebooks():
    with pytest.raises(ValueError, match="no notebook starts so; the notebooks are 01_"):
        execute.find_notebook("99")
