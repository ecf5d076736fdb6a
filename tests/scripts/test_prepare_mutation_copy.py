"""make mutants' copy preparation: jit decorators moved below their functions (same functions,
now mutable), and the copy's module list restricted on request."""

import ast
import importlib.util
import textwrap
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "prepare_mutation_copy.py"
spec = importlib.util.spec_from_file_location("prepare_mutation_copy", SCRIPT)
prepare = importlib.util.module_from_spec(spec)
spec.loader.exec_module(prepare)

SOURCE = textwrap.dedent(
    '''
    import functools
    from functools import partial

    import jax
    import jax.numpy as jnp


    @partial(jax.jit, static_argnames=("power",))
    def raised(x, power):
        """x to the power."""
        return x**power


    @jax.jit
    def doubled(x):
        return 2 * x


    @functools.cache
    def cached(n):
        return n + 1


    def plain(x):
        return doubled(x) + raised(x, 2)
    '''
)

PYPROJECT = textwrap.dedent(
    """
    [tool.mutmut]
    only_mutate = [
        "pkg/a.py",
        "pkg/b.py",
    ]
    other = 1
    """
)


def decorators(source):
    return {
        node.name: [ast.unparse(d) for d in node.decorator_list]
        for node in ast.parse(source).body
        if isinstance(node, ast.FunctionDef)
    }


def test_jit_decorators_move_below_their_functions_and_nothing_else_changes():
    moved = prepare.undecorate(SOURCE)
    assert decorators(moved) == {
        "raised": [],
        "doubled": [],
        "cached": ["functools.cache"],  # not a jit: left as it is
        "plain": [],
    }
    assert "raised = partial(jax.jit, static_argnames=('power',))(raised)" in moved
    assert "doubled = jax.jit(doubled)" in moved
    before, after = {}, {}
    exec(compile(SOURCE, "before", "exec"), before)
    exec(compile(moved, "after", "exec"), after)
    for namespace in (before, after):
        assert float(namespace["plain"](3.0)) == 15.0  # 2 * 3 + 3 ** 2, through both jits
        assert namespace["raised"].__doc__ == "x to the power."  # jit keeps the function's doc
    assert prepare.undecorate(moved) == moved  # nothing left to move


def test_the_module_list_is_restricted_to_the_modules_asked_for():
    restricted = prepare.restrict_modules(PYPROJECT, ["pkg/b.py"])
    assert 'only_mutate = ["pkg/b.py"]' in restricted
    assert "pkg/a.py" not in restricted
    assert "other = 1" in restricted


def test_a_module_outside_the_list_is_refused_with_the_allowed_ones():
    with pytest.raises(ValueError, match=r"\['pkg/c.py'\].*allowed: \['pkg/a.py', 'pkg/b.py'\]"):
        prepare.restrict_modules(PYPROJECT, ["pkg/c.py"])


def test_main_prepares_only_the_restricted_modules(tmp_path):
    (tmp_path / "pkg").mkdir()
    (tmp_path / "pyproject.toml").write_text(PYPROJECT)
    for name in ("a", "b"):
        (tmp_path / "pkg" / f"{name}.py").write_text(SOURCE)
    prepare.main(tmp_path, ["pkg/b.py"])
    assert decorators((tmp_path / "pkg" / "b.py").read_text())["doubled"] == []
    assert (tmp_path / "pkg" / "a.py").read_text() == SOURCE  # not mutated, so not touched
