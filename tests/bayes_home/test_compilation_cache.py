"""Tests of where the compilation cache lives and how it is kept in bounds."""

import contextlib
import os
import subprocess
import sys
from pathlib import Path

import jax
import pytest

from bayes_home import cli, compilation_cache
from bayes_home.cli import bench as cli_bench
from bayes_home.cli import report as cli_report
from bayes_home.compilation_cache import (
    CACHE_VARIABLE,
    cache_folder,
    jax_cache_folder,
    prune,
    use_for_jax,
)


def test_the_variable_wins_then_xdg_then_the_home_folder(tmp_path, monkeypatch):
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    both = {CACHE_VARIABLE: str(tmp_path / "mine"), "XDG_CACHE_HOME": str(tmp_path / "xdg")}
    assert cache_folder(both) == tmp_path / "mine"
    assert (
        cache_folder({"XDG_CACHE_HOME": str(tmp_path / "xdg")}) == tmp_path / "xdg" / "bayes-home"
    )
    assert cache_folder({CACHE_VARIABLE: "", "XDG_CACHE_HOME": ""}) == (
        tmp_path / "home" / ".cache" / "bayes-home"
    )  # empty values count as unset, as the XDG specification asks
    assert jax_cache_folder(both) == tmp_path / "mine" / "jax"


def test_the_suite_compiles_into_the_users_cache_unless_jax_is_given_one():
    given = os.environ.get("JAX_COMPILATION_CACHE_DIR")
    expected = Path(given) if given else jax_cache_folder(os.environ)
    assert Path(jax.config.jax_compilation_cache_dir) == expected


def _entries(folder: Path, sizes: list[int]) -> list[Path]:
    """Files of the given sizes in ``folder``, written one second apart, oldest first."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for index, size in enumerate(sizes):
        path = folder / f"entry{index}-cache"
        path.write_bytes(b"x" * size)
        os.utime(path, (1_000_000 + index, 1_000_000 + index))
        paths.append(path)
    return paths


def test_prune_leaves_a_cache_within_its_bound_alone(tmp_path):
    paths = _entries(tmp_path, [100, 100, 100])
    assert prune(tmp_path, max_bytes=300, keep_bytes=100) == 0
    assert all(path.exists() for path in paths)


def test_prune_deletes_the_oldest_down_to_what_it_keeps(tmp_path):
    paths = _entries(tmp_path, [100, 50, 100, 100])  # 350 bytes > 300
    (tmp_path / "subfolder").mkdir()  # not an entry: neither counted nor deleted
    assert prune(tmp_path, max_bytes=300, keep_bytes=200) == 2  # 350 → 250 → 200
    assert [path.exists() for path in paths] == [False, False, True, True]
    assert (tmp_path / "subfolder").is_dir()


def test_prune_of_a_missing_folder_does_nothing(tmp_path):
    assert prune(tmp_path / "nowhere", max_bytes=0, keep_bytes=0) == 0


def test_a_cache_jax_already_has_is_left_alone():
    before = jax.config.jax_compilation_cache_dir
    assert use_for_jax() is None  # the suite set one
    assert jax.config.jax_compilation_cache_dir == before


def test_without_a_cache_jax_compiles_into_the_users(tmp_path):
    environment = {k: v for k, v in os.environ.items() if k != "JAX_COMPILATION_CACHE_DIR"}
    environment[CACHE_VARIABLE] = str(tmp_path)
    script = "import jax; from bayes_home.compilation_cache import use_for_jax; "
    script += "print(use_for_jax(), jax.config.jax_compilation_cache_dir)"
    out = subprocess.run(
        [sys.executable, "-c", script], env=environment, capture_output=True, text=True, check=True
    ).stdout.split()
    assert out == [str(tmp_path / "jax")] * 2


@pytest.mark.parametrize(("argv", "uses_cache"), [(["report", "runs"], True), (["bench"], False)])
def test_the_command_compiles_into_the_cache_except_when_it_times_compiling(
    monkeypatch, argv, uses_cache
):
    """The commands themselves are replaced: only the choice of cache is under test."""
    calls = []
    monkeypatch.setattr(cli, "use_for_jax", lambda: calls.append(True))
    monkeypatch.setattr(cli_report, "run_report", lambda args: 0)
    monkeypatch.setattr(cli_bench, "run", lambda args: 0)
    assert cli.main(argv) == 0
    assert calls == ([True] if uses_cache else [])


def test_prune_skips_an_entry_another_process_deleted_meanwhile(tmp_path, monkeypatch):
    """The listing still names the file (its type cached), but it is gone when stat asks."""
    paths = _entries(tmp_path, [100, 100, 100, 100])
    listed = os.scandir

    def listing_then_deletion(folder):
        entries = list(listed(folder))
        paths[0].unlink()
        return contextlib.nullcontext(entries)

    monkeypatch.setattr(compilation_cache.os, "scandir", listing_then_deletion)
    assert prune(tmp_path, max_bytes=250, keep_bytes=150) == 2  # 300 left → 200 → 100
    assert [path.exists() for path in paths] == [False, False, False, True]
