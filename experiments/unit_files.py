"""A finished unit on disk: its arrays, the record of its settings, the code version that made it.

A unit is reused only if both match: the record (every setting its result depends on) and the
code version (``code_version``: the git revision, whether the tree had uncommitted changes to
tracked files, and then a digest of those changes). So a resumed experiment never mixes results
of two versions of the code. The code version is stored beside the results, never in them.
"""

from __future__ import annotations

import hashlib
import io
import json
import subprocess
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from bayes_home.provenance import git_revision
from inference.files import atomic_write

__all__ = ["code_version", "load_unit", "read_unit", "save_unit"]


def _uncommitted_digest(source: Path) -> str | None:
    """A digest of the tracked files' uncommitted changes (``git diff HEAD``), if git answers."""
    try:
        diff = subprocess.run(
            ["git", "diff", "HEAD", "--no-ext-diff", "--no-color", "--binary"],
            cwd=source,
            capture_output=True,
            check=True,
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    return hashlib.sha256(diff).hexdigest()[:16]


def code_version() -> dict[str, Any]:
    """The version of the code that computes a unit: the git revision (``None`` outside a git
    checkout), whether the tree has uncommitted changes to tracked files, and for a dirty tree a
    digest of those changes, so that two dirty trees match only with the same changes
    (untracked files are not looked at)."""
    revision = git_revision()  # the revision run.json records ("+dirty" when dirty)
    if revision is None:
        return {"git_revision": None, "dirty": False, "changes": None}
    dirty = revision.endswith("+dirty")
    changes = _uncommitted_digest(Path(__file__).resolve().parent) if dirty else None
    return {"git_revision": revision.removesuffix("+dirty"), "dirty": dirty, "changes": changes}


def _describe(code: Mapping[str, Any]) -> str:
    """A code version in one phrase, for messages."""
    revision = code.get("git_revision") or "unknown revision"
    if not code.get("dirty"):
        return f"{revision} (clean)"
    return f"{revision} with uncommitted changes {code.get('changes')}"


def save_unit(
    path: Path,
    record: Mapping[str, Any],
    result: NamedTuple,
    code: Mapping[str, Any] | None = None,
) -> None:
    """Save a unit's arrays (a NamedTuple of arrays) with its settings record and the version of
    the code that made it (default: ``code_version()`` now), atomically."""
    code = code_version() if code is None else code
    buffer = io.BytesIO()
    np.savez_compressed(
        buffer,
        record=json.dumps(record, sort_keys=True),
        code=json.dumps(code, sort_keys=True),
        **result._asdict(),
    )
    atomic_write(path, buffer.getvalue())


def read_unit(
    path: Path, record: Mapping[str, Any], result_type: type, code: Mapping[str, Any]
) -> tuple[Any, str | None]:
    """(the unit at ``path`` or None, why a saved unit is not reused or None): a unit of other
    settings is silently not reused; one of other code, or a file that cannot be read as a
    unit, is not reused with the reason."""
    if not path.exists():
        return None, None
    try:
        return _read_unit_file(path, record, result_type, code)
    except OSError as error:
        return None, f"unreadable ({error.strerror or error})"
    except (ValueError, KeyError, zipfile.BadZipFile):  # numpy calls any non-archive "pickled"
        return None, "not a unit file (an .npz archive with a record and the result's arrays)"


def _read_unit_file(
    path: Path, record: Mapping[str, Any], result_type: type, code: Mapping[str, Any]
) -> tuple[Any, str | None]:
    """``read_unit`` of a file that exists; numpy's and zipfile's errors pass through."""
    with np.load(path, allow_pickle=False) as data:
        if str(data["record"]) != json.dumps(record, sort_keys=True):
            return None, None
        if not set(result_type._fields) <= set(data.files):
            return None, None
        if "code" not in data.files:
            return None, "saved without a code revision (by an older bayes-home)"
        saved = json.loads(str(data["code"]))
        if saved != dict(code):
            return None, f"computed by code {_describe(saved)}, the code is now {_describe(code)}"
        return result_type(**{name: data[name] for name in result_type._fields}), None


def load_unit(
    path: Path,
    record: Mapping[str, Any],
    result_type: type,
    code: Mapping[str, Any] | None = None,
):
    """The unit stored at ``path`` if it exists and was made with ``record`` by the code
    ``code`` (default: ``code_version()`` now); else None."""
    code = code_version() if code is None else code
    return read_unit(path, record, result_type, code)[0]
