"""Where JAX's persistent compilation cache lives: one folder per user, shared by every checkout.

JAX keys a compiled XLA program by what it computes (the program with its source locations
stripped), the JAX and jaxlib versions, the backend and the XLA flags; a key says nothing of the
folder the code was run from. So one cache serves every clone and branch on a machine, and a
fresh clone's test run compiles only the programs its code changed. The folder is
``$BAYES_HOME_CACHE`` if set, else ``$XDG_CACHE_HOME/bayes-home``, else ``~/.cache/bayes-home``;
the cache is its ``jax/`` subfolder. This module imports nothing heavy: the test suite and the
notebook runner read it before JAX starts.

Every code change adds programs, so the folder grows; :func:`prune` (run by the test suite at
its start) deletes the oldest entries once it passes ``MAX_BYTES``, down to ``KEEP_BYTES``. A
deleted program that is still wanted is compiled again, nothing worse.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

__all__ = ["CACHE_VARIABLE", "KEEP_BYTES", "MAX_BYTES", "cache_folder", "jax_cache_folder", "prune"]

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
    entries = []
    for path in folder.glob("*") if folder.is_dir() else ():
        try:
            status = path.stat()
        except FileNotFoundError:
            continue
        if path.is_file():
            entries.append((status.st_mtime, status.st_size, path))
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
