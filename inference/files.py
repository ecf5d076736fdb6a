"""Output files shared by every writer in the project: atomic writes and early path checks.

``atomic_write`` writes a temporary file beside the target, then renames it over the target, so
a reader (or a run interrupted half-way) sees the old file or the whole new one, never a part.
What it does with the file's mode and with symlinks follows what ``open(path, "w")`` would do:

- a **new file** gets ``0o666 & ~umask`` (and the folder's default ACL, if any), as a plain
  ``open`` would give it;
- **replacing a file** keeps its permission bits (``chmod`` survives a rewrite); the new file
  belongs to the user who writes it, and other hard links to the old file keep the old content
  (a rename gives the path a new inode). Unlike ``open``, a read-only file is replaced too (a
  rename needs only the folder's write permission) and stays read-only;
- **a symlink** at the path is followed (a chain of them too): the file it points to is
  replaced, atomically, by a temporary in the target's folder; the link itself stays. A dangling
  link creates its target.

``check_output_folder`` and ``check_output_file`` refuse an output path that cannot be written
(a file where a folder is needed, a folder where a file is needed, an unwritable folder) with a
``ValueError`` naming the option, the path and what is allowed: commands call them before their
work starts, so a bad ``--out`` costs nothing.
"""

from __future__ import annotations

import os
import secrets
import stat
from collections.abc import Iterable
from pathlib import Path

__all__ = [
    "atomic_write",
    "check_output_file",
    "check_output_folder",
    "create_temporary",
    "output_target",
    "replace_with_temporary",
]

_NEW_FILE_MODE = 0o666  # what open(path, "w") asks for; the kernel applies the umask


def output_target(path: str | os.PathLike) -> Path:
    """The file a write to ``path`` replaces: ``path`` itself, or the end of its symlink chain."""
    path = Path(path)
    return Path(os.path.realpath(path)) if path.is_symlink() else path


def _open_temporary(target: Path) -> tuple[int, Path]:
    """(write handle, path) of a new file ``.<name>.<random>.tmp`` in ``target``'s folder
    (created if missing), made as ``open`` makes a file: mode ``0o666 & ~umask``."""
    target.parent.mkdir(parents=True, exist_ok=True)
    while True:
        temporary = target.parent / f".{target.name}.{secrets.token_hex(4)}.tmp"
        try:
            return os.open(
                temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL, _NEW_FILE_MODE
            ), temporary
        except FileExistsError:
            continue


def create_temporary(target: str | os.PathLike) -> Path:
    """A new empty file in ``target``'s folder (created if missing), named
    ``.<name>.<random>.tmp``, mode ``0o666 & ~umask``, for a writer that opens files by name;
    ``replace_with_temporary`` then puts it in place (or the caller removes it)."""
    handle, temporary = _open_temporary(Path(target))
    os.close(handle)
    return temporary


def replace_with_temporary(temporary: str | os.PathLike, target: str | os.PathLike) -> None:
    """Rename ``temporary`` over ``target`` (same folder), first giving it the permission bits
    of the file it replaces, if there is one."""
    try:
        os.chmod(temporary, stat.S_IMODE(os.stat(target).st_mode))
    except FileNotFoundError:
        pass  # a new file keeps the mode it was created with
    os.replace(temporary, target)


def atomic_write(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` so that readers see the old file or the whole new one.

    The temporary file lives in the target's folder (created if missing), so the final
    ``os.replace`` is a rename on one file system; on any error it is removed. Modes and
    symlinks: see the module's docstring (a new file gets ``0o666 & ~umask``, a replaced one
    keeps its mode, a symlink is followed and its target replaced).
    """
    target = output_target(path)
    handle, temporary = _open_temporary(target)
    try:
        with os.fdopen(handle, "wb") as stream:
            stream.write(data)
        replace_with_temporary(temporary, target)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


def _nearest_existing(path: Path) -> Path:
    """``path`` or its closest ancestor that exists (a dangling symlink counts as existing)."""
    while not (path.exists() or path.is_symlink()) and path.parent != path:
        path = path.parent
    return path


def check_output_folder(path: str | os.PathLike, option: str, files: Iterable[str] = ()) -> None:
    """ValueError unless ``path`` can be (or become) a folder this process writes into.

    ``path`` may exist (a folder, writable) or not (its closest existing ancestor must be a
    writable folder, so it can be created). ``files`` are names to be written inside it: none
    may be an existing folder. ``option`` (such as ``"--out"``) starts the message.
    """
    path = Path(path)
    existing = _nearest_existing(path)
    if not existing.is_dir():
        where = "it" if existing == path else f"{existing}"
        raise ValueError(
            f"{option} {path}: {where} exists and is not a folder; give a folder that exists "
            "or can be created"
        )
    if not os.access(existing, os.W_OK | os.X_OK):
        raise ValueError(f"{option} {path}: the folder {existing} is not writable")
    for name in files:
        if output_target(path / name).is_dir():
            raise ValueError(
                f"{option} {path}: {path / name} is a folder; it must be a file or absent"
            )


def check_output_file(path: str | os.PathLike, option: str) -> None:
    """ValueError unless ``path`` can be written as a file (by ``atomic_write``): it is not a
    folder, and the folder of its target (symlinks followed) exists or can be created and is
    writable. ``option`` (such as ``"--log"``) starts the message."""
    path = Path(path)
    target = output_target(path)
    if target.is_dir():
        raise ValueError(f"{option} {path}: is a folder; give a file name")
    existing = _nearest_existing(target.parent)
    if not existing.is_dir():
        raise ValueError(
            f"{option} {path}: {existing} exists and is not a folder; the file's folder must "
            "exist or be creatable"
        )
    if not os.access(existing, os.W_OK | os.X_OK):
        raise ValueError(f"{option} {path}: the folder {existing} is not writable")
