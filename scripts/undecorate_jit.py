"""Make jitted functions mutable in make mutants' copy of the tree (never run on the sources).

mutmut 3 does not mutate a decorated function (its decorator runs at definition time), so
``@partial(jax.jit, ...)`` on ``jsd_rule`` would leave its body untested. In each file given, a
top-level function whose decorators mention ``jit`` loses them and is wrapped after its body
instead (``name = partial(jax.jit, ...)(name)``): the same function at import, but its body now
has mutants. Usage: ``python scripts/undecorate_jit.py COPY`` rewrites the files of COPY's
``pyproject.toml`` ``[tool.mutmut] only_mutate`` (paths ending in ``.py``).
"""

import ast
import sys
import tomllib
from pathlib import Path


def undecorate(source: str) -> str:
    """``source`` with each top-level jit decorator moved below its function as an assignment."""
    lines = source.splitlines(keepends=True)
    functions = [
        node
        for node in ast.parse(source).body
        if isinstance(node, ast.FunctionDef)
        and node.decorator_list
        and any("jit" in ast.unparse(decorator) for decorator in node.decorator_list)
    ]
    for function in reversed(functions):  # from the end, so earlier line numbers stay valid
        wrapped = function.name
        for decorator in reversed(function.decorator_list):  # innermost first
            wrapped = f"{ast.unparse(decorator)}({wrapped})"
        first = function.decorator_list[0].lineno - 1
        last = function.decorator_list[-1].end_lineno
        lines.insert(function.end_lineno, f"\n\n{function.name} = {wrapped}\n")
        del lines[first:last]
    return "".join(lines)


def main(copy: Path) -> None:
    settings = tomllib.loads((copy / "pyproject.toml").read_text())["tool"]["mutmut"]
    for name in settings["only_mutate"]:
        if name.endswith(".py"):
            path = copy / name
            path.write_text(undecorate(path.read_text()))


if __name__ == "__main__":
    main(Path(sys.argv[1]))
