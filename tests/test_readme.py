"""The README's examples run: every ``python`` block after a ``<!-- example: NAME -->`` line is
executed as it stands, so the README cannot drift from the API."""

import contextlib
import io
import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
EXAMPLE = re.compile(r"<!-- example: (?P<name>[\w-]+) -->\s*```python\n(?P<code>.*?)```", re.S)
EXAMPLES = {m["name"]: m["code"] for m in EXAMPLE.finditer(README.read_text(encoding="utf-8"))}


def test_the_readme_has_its_examples():
    for name in ("own-controller", "rl-environment", "rl-functional"):
        assert name in EXAMPLES, sorted(EXAMPLES)


@pytest.mark.parametrize("name", sorted(EXAMPLES))
def test_readme_example_runs(name):
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        exec(compile(EXAMPLES[name], f"README.md example {name}", "exec"), {})
    assert printed.getvalue().strip(), f"example {name} printed nothing"
