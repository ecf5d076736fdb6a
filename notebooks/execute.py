"""Execute the teaching notebooks: each jupytext percent script (``NN_name.py``) becomes an
executed ``.ipynb`` (outputs and figures inside) that opens on any Jupyter front end.

    python notebooks/execute.py                 # all notebooks, their own settings
    python notebooks/execute.py 03 --small      # one notebook, the test suite's small settings
    python notebooks/execute.py --set 02 DRAWS=50 --out /tmp/nb

A notebook's settings are the assignments in its cell tagged ``parameters``. Other values go into
a cell inserted after it (as papermill does), so the notebook reads top to bottom as written; the
small settings of the test suite are in ``small.toml`` beside this file. Kernels run in this
folder and share the project's JAX compilation cache (per user, shared by every clone:
``bayes_home.compilation_cache``) and the trained occupants the notebooks keep in
``notebooks/cache/``.
"""

from __future__ import annotations

import argparse
import ast
import os
import sys
import time
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from bayes_home.compilation_cache import jax_cache_folder

FOLDER = Path(__file__).resolve().parent
EXECUTED = FOLDER / "executed"
SMALL_SETTINGS = FOLDER / "small.toml"
PARAMETERS_TAG = "parameters"
INJECTED_TAG = "injected-parameters"


def notebook_sources() -> list[Path]:
    """The notebooks' percent scripts, in reading order (``01_…py``, ``02_…py``, …)."""
    return sorted(FOLDER.glob("[0-9][0-9]_*.py"))


def find_notebook(name: str) -> Path:
    """The source whose file name starts with ``name`` (``03`` or ``03_online_belief``)."""
    matches = [path for path in notebook_sources() if path.stem.startswith(name)]
    if len(matches) != 1:
        known = ", ".join(path.stem for path in notebook_sources())
        what = "no notebook" if not matches else "more than one notebook"
        raise ValueError(f"notebook {name!r}: {what} starts so; the notebooks are {known}")
    return matches[0]


def small_settings(source: Path) -> dict[str, Any]:
    """The test suite's small settings of a notebook (its table in ``small.toml``)."""
    with SMALL_SETTINGS.open("rb") as handle:
        return dict(tomllib.load(handle).get(source.stem, {}))


def read_notebook(source: Path):
    """The notebook of a percent script (jupytext)."""
    import jupytext

    return jupytext.read(source)


def parameter_names(notebook) -> tuple[int, set[str]]:
    """The index of the cell tagged ``parameters`` and the names it assigns."""
    tagged = [
        i
        for i, cell in enumerate(notebook.cells)
        if PARAMETERS_TAG in cell.get("metadata", {}).get("tags", [])
    ]
    if len(tagged) != 1:
        raise ValueError(
            f"a notebook needs one cell tagged {PARAMETERS_TAG!r}, found {len(tagged)}"
        )
    tree = ast.parse(notebook.cells[tagged[0]].source)
    names = {
        target.id
        for node in tree.body
        if isinstance(node, ast.Assign | ast.AnnAssign)
        for target in (node.targets if isinstance(node, ast.Assign) else [node.target])
        if isinstance(target, ast.Name)
    }
    return tagged[0], names


def with_settings(notebook, settings: Mapping[str, Any]):
    """The notebook with ``settings`` assigned in a cell after its parameters cell; a name the
    parameters cell does not assign is refused (a misspelt setting would change nothing)."""
    import nbformat

    if not settings:
        return notebook
    index, names = parameter_names(notebook)
    unknown = sorted(set(settings) - names)
    if unknown:
        raise ValueError(
            f"setting {unknown[0]!r} is not assigned in the parameters cell; "
            f"its settings are {', '.join(sorted(names))}"
        )
    lines = ["# Settings given to this run (they replace the ones above)"]
    lines += [f"{name} = {value!r}" for name, value in settings.items()]
    cell = nbformat.v4.new_code_cell("\n".join(lines), metadata={"tags": [INJECTED_TAG]})
    notebook.cells.insert(index + 1, cell)
    return notebook


def execute(
    source: Path, settings: Mapping[str, Any] | None = None, timeout: int = 1800
) -> tuple[Any, float]:
    """Run the notebook of ``source`` top to bottom in a fresh kernel (in this folder); the
    executed notebook and its wall time in seconds. A failing cell raises nbclient's
    ``CellExecutionError`` with the cell and its traceback."""
    from nbclient import NotebookClient

    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(jax_cache_folder()))
    # every compile is kept: a notebook's many small programs (filter tables, one-off jits) would
    # otherwise compile again in each kernel, seconds each under load
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
    notebook = with_settings(read_notebook(source), settings or {})
    client = NotebookClient(
        notebook,
        timeout=timeout,
        kernel_name="python3",
        resources={"metadata": {"path": str(FOLDER)}},
    )
    start = time.perf_counter()
    client.execute()
    return notebook, time.perf_counter() - start


def write_executed(notebook, source: Path, out: Path) -> Path:
    """Write the executed notebook as ``out/<name>.ipynb``."""
    import nbformat

    out.mkdir(parents=True, exist_ok=True)
    target = out / f"{source.stem}.ipynb"
    nbformat.write(notebook, target)
    return target


def _value(text: str) -> Any:
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return text


def parse_arguments(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=__doc__.split("\n\n", 1)[1],
    )
    parser.add_argument("names", nargs="*", help="notebooks to run (default: all), e.g. 01 03")
    parser.add_argument("--small", action="store_true", help="the test suite's small settings")
    parser.add_argument(
        "--set",
        nargs=2,
        action="append",
        default=[],
        metavar=("NOTEBOOK", "NAME=VALUE"),
        help="one setting of one notebook (a Python literal), after --small's; repeatable",
    )
    parser.add_argument("--out", type=Path, default=EXECUTED, help=f"default {EXECUTED.name}/")
    parser.add_argument("--timeout", type=int, default=1800, help="seconds per cell (1800)")
    return parser.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_arguments(argv)
    try:
        sources = [find_notebook(n) for n in args.names] if args.names else notebook_sources()
        extra: dict[Path, dict[str, Any]] = {}
        for name, assignment in args.set:
            key, sep, text = assignment.partition("=")
            if not sep:
                raise ValueError(f"--set {name} {assignment}: write NAME=VALUE")
            extra.setdefault(find_notebook(name), {})[key.strip()] = _value(text.strip())
    except ValueError as error:
        print(f"execute.py: {error}", file=sys.stderr)
        return 2
    for source in sources:
        settings = (small_settings(source) if args.small else {}) | extra.get(source, {})
        notebook, seconds = execute(source, settings, args.timeout)
        target = write_executed(notebook, source, args.out)
        print(f"{source.stem}: {seconds:.0f} s -> {target}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
