"""Tests of where the compilation cache lives and how it is kept in bounds."""

import os
from pathlib import Path

import jax

from bayes_home.compilation_cache import CACHE_VARIABLE, cache_folder, jax_cache_folder, prune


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


def test_the_suite_compiles_into_the_users_cache():
    assert Path(jax.config.jax_compilation_cache_dir) == jax_cache_folder(os.environ)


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
