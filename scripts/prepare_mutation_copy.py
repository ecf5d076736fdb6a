"""Prepare make mutants' copy of the tree (never run on the sources).

``python scripts/prepare_mutation_copy.py COPY [MODULE ...]``:

- with MODULEs (paths such as ``inference/filter.py``), the copy's ``pyproject.toml`` mutates
  only them (``[tool.mutmut] only_mutate``); each must be one the project's list names;
- in every module to mutate, each top-level function whose decorators mention ``jit`` loses them
  and is wrapped after its body instead (``name = partial(jax.jit, ...)(name)``): the same
  function at import, but mutmut 3, which leaves decorated functions alone, now mutates its body
  (without this ``jsd_rule``, ``bayes_rule`` and ``ks_rule`` had no mutants).
"""

import ast
import re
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


def restrict_modules(pyproject: str, modules: list[str]) -> str:
    """``pyproject`` (text) whose ``only_mutate`` lists ``modules`` alone. ValueError naming any
    module the project's list does not hold."""
    listed = tomllib.loads(pyproject)["tool"]["mutmut"]["only_mutate"]
    unknown = [module for module in modules if module not in listed]
    if unknown:
        raise ValueError(f"modules {unknown}: not in [tool.mutmut] only_mutate; allowed: {listed}")
    replacement = "only_mutate = [" + ", ".join(f'"{module}"' for module in modules) + "]"
    return re.sub(r"(?ms)^only_mutate = \[.*?\]", replacement, pyproject, count=1)


def main(copy: Path, modules: list[str]) -> None:
    pyproject = copy / "pyproject.toml"
    if modules:
        pyproject.write_text(restrict_modules(pyproject.read_text(), modules))
    for name in tomllib.loads(pyproject.read_text())["tool"]["mutmut"]["only_mutate"]:
        if name.endswith(".py"):
            path = copy / name
            path.write_text(undecorate(path.read_text()))


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    try:
        main(Path(sys.argv[1]), sys.argv[2:])
    except (ValueError, FileNotFoundError) as error:
        sys.exit(f"prepare_mutation_copy: {error}")
