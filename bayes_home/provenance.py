"""What a run writes beside its outputs: resolved config, seeds, package versions, git revision.

A step log and its run record are one unit (:class:`LogWithRecord`): the log is streamed into a
temporary beside it, the record (which holds the log's SHA-256 and size) into another, and only
then are they renamed into place — with Ctrl-C and SIGTERM held back — in the order: remove the
old record, rename the log, rename the record. Guarantee: an error or Ctrl-C at any point leaves
the previous log and record (or none) untouched, or both new ones; a harder stop (SIGKILL, power
loss) between the renames leaves the new log without a record, never beside the old record.
:func:`record_describes_log` checks a pair.
"""

from __future__ import annotations

import contextlib
import datetime
import hashlib
import json
import os
import platform
import signal
import subprocess
import threading
from importlib import metadata
from pathlib import Path
from typing import Any

from inference.files import atomic_write, create_temporary, output_target

__all__ = [
    "LogWithRecord",
    "git_revision",
    "record_describes_log",
    "run_metadata",
    "write_run_metadata",
]

_PACKAGES = ("bayes-home", "jax", "jaxlib", "numpyro", "arviz", "numpy", "scipy", "matplotlib")


def git_revision() -> str | None:
    """The source tree's git revision (with '+dirty' when it has uncommitted changes), if any."""
    source = Path(__file__).resolve().parent
    try:
        revision = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=source, capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=source,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None
    return revision + ("+dirty" if dirty else "")


def run_metadata(config: dict[str, Any], seeds: list[int], command: list[str]) -> dict[str, Any]:
    """A JSON-ready record of how a run was made."""
    versions = {}
    for package in _PACKAGES:
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            versions[package] = None
    return {
        "command": command,
        "config": config,
        "seeds": seeds,
        "versions": versions,
        "python": platform.python_version(),
        "git_revision": git_revision(),
        "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
    }


def write_run_metadata(path: Path, record: dict[str, Any]) -> None:
    """Write the record as JSON atomically."""
    atomic_write(path, json.dumps(record, indent=2).encode())


@contextlib.contextmanager
def _signals_held():
    """Hold SIGINT and SIGTERM back for the block (main thread only), then deliver them."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    previous = {
        number: signal.signal(number, lambda received, frame: caught.append(received))
        for number in (signal.SIGINT, signal.SIGTERM)
    }
    try:
        yield
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)
        for number in caught:
            if number == signal.SIGINT:
                raise KeyboardInterrupt
            os.kill(os.getpid(), number)


class LogWithRecord:
    """A log file and its JSON run record, written as one unit (see the module docstring).

    ``with LogWithRecord(log, record) as unit: unit.write(bytes) …; unit.commit(dict)``; leaving
    the block without ``commit`` (an error, Ctrl-C) removes the temporaries and changes nothing.
    """

    def __init__(self, log_path: str | os.PathLike, record_path: str | os.PathLike):
        self.log_path, self.record_path = Path(log_path), Path(record_path)
        self._targets = (output_target(self.log_path), output_target(self.record_path))
        self._temporaries: list[Path] = [create_temporary(self._targets[0])]
        self._stream = open(self._temporaries[0], "wb")  # noqa: SIM115 (closed by commit/exit)
        self._hash, self._size = hashlib.sha256(), 0

    def __enter__(self) -> LogWithRecord:
        return self

    def __exit__(self, *exc_info) -> None:
        self._stream.close()
        for temporary in self._temporaries:
            temporary.unlink(missing_ok=True)

    def write(self, data: bytes) -> None:
        """Append ``data`` to the new log."""
        self._stream.write(data)
        self._hash.update(data)
        self._size += len(data)

    def commit(self, record: dict[str, Any]) -> dict[str, Any]:
        """Write ``record`` (plus the log's name, size and SHA-256) and put both files in place."""
        self._stream.close()
        log_target, record_target = self._targets
        record = record | {
            "log": {"file": self.log_path.name, "bytes": self._size,
                    "sha256": self._hash.hexdigest()}
        }  # fmt: skip
        self._temporaries.append(create_temporary(record_target))
        self._temporaries[1].write_bytes(json.dumps(record, indent=2).encode())
        with _signals_held():
            record_target.unlink(missing_ok=True)  # never a new log beside the old record
            os.replace(self._temporaries[0], log_target)
            os.replace(self._temporaries[1], record_target)
        self._temporaries.clear()
        return record


def record_describes_log(record_path: str | os.PathLike, log_path: str | os.PathLike) -> bool:
    """Whether the run record exists and holds the SHA-256 and size of the log as it is now."""
    try:
        described = json.loads(Path(record_path).read_text())["log"]
        data = Path(log_path).read_bytes()
    except (OSError, ValueError, KeyError, TypeError):
        return False
    return (
        described.get("bytes") == len(data)
        and described.get("sha256") == hashlib.sha256(data).hexdigest()
    )
