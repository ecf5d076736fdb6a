"""Where JAX's persistent compilation cache lives: one folder per user, shared by every checkout.

JAX keys a compiled XLA program by what it computes (the program with its source locations
stripped), the JAX and jaxlib versions, the backend and the XLA flags; a key says nothing of the
folder the code was run from. So one cache serves every clone and branch on a machine, and a
fresh clone's test run compiles only the programs its code changed. The folder is
``$BAYES_HOME_CACHE`` if set, else ``$XDG_CACHE_HOME/bayes-home``, else ``~/.cache/bayes-home``;
the cache is its ``jax/`` subfolder. The test suite and the ``bayes-home`` command
(:func:`use_for_jax`; not ``bench``, whose compile times would then be cache loads) and the
notebook runner's kernels all compile into it. This module imports JAX only in
:func:`use_for_jax`: the test suite and the notebook runner read it before JAX starts.

Every code change adds programs, so the folder grows; :func:`prune` (run by the test suite and
the command at their start) deletes the oldest entries once it passes ``MAX_BYTES``, down to
``KEEP_BYTES``. A deleted program that is still wanted is compiled again, nothing worse.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

__all__ = [
    "CACHE_VARIABLE",
    "KEEP_BYTES",
    "MAX_BYTES",
    "cache_folder",
    "jax_cache_folder",
    "prune",
    "use_for_jax",
]

CACHE_VARIABLE = "BAYES_HOME_CACHE"
# [choice] A cold run of the test suite and the notebooks writes about 60 MB; 2 GiB holds many
# versions of the code, and pruning to 1 GiB keeps the recent ones.
MAX_BYTES = 2 * 1024**3
KEEP_BYTES = 1024**3


def cache_folder(environ: Mapping[str, str] = os.environ) -> Path:
    """The project's cache folder for this user (see the module's docstring)."""
    if environ.get(CACHE_VARIABLE):
        return Path(environ[CACHE_VARIABLE]).expanduser()
    base = environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base).expanduser() / "bayes-home"


def jax_cache_folder(environ: Mapping[str, str] = os.environ) -> Path:
    """The folder of JAX's persistent compilation cache: ``cache_folder() / "jax"``."""
    return cache_folder(environ) / "jax"


def prune(folder: Path, max_bytes: int = MAX_BYTES, keep_bytes: int = KEEP_BYTES) -> int:
    """If the files directly in ``folder`` take more than ``max_bytes``, delete the least
    recently written until at most ``keep_bytes`` remain; the number deleted. A missing folder,
    or a file another process deletes meanwhile, is no error."""
    if not folder.is_dir():
        return 0
    entries = []
    with os.scandir(folder) as listing:
        for entry in listing:
            try:
                if entry.is_file(follow_symlinks=False):
                    status = entry.stat(follow_symlinks=False)
                    entries.append((status.st_mtime, status.st_size, Path(entry.path)))
            except FileNotFoundError:
                continue
    total = sum(size for _, size, _ in entries)
    if total <= max_bytes:
        return 0
    deleted = 0
    for _, size, path in sorted(entries, key=lambda entry: entry[0]):
        if total <= keep_bytes:
            break
        path.unlink(missing_ok=True)
        total -= size
        deleted += 1
    return deleted


def use_for_jax(prune_first: bool = True) -> Path | None:
    """Point JAX's persistent compilation cache at this user's folder (pruned first, unless
    ``prune_first`` is False), unless JAX has one already (``JAX_COMPILATION_CACHE_DIR``, or set
    earlier in the process); the folder, or None when JAX's setting was left alone. Programs that
    compile in less than ``jax_persistent_cache_min_compile_time_secs`` (JAX's default 1 s) are
    not kept."""
    import jax

    if jax.config.jax_compilation_cache_dir:
        return None
    folder = jax_cache_folder()
    if prune_first:
        prune(folder)
    jax.config.update("jax_compilation_cache_dir", str(folder))
    return folder
