"""What a run writes beside its outputs: resolved config, seeds, package versions, git revision."""

from __future__ import annotations

import datetime
import json
import platform
import subprocess
from importlib import metadata
from pathlib import Path
from typing import Any

from inference.files import atomic_write

__all__ = ["run_metadata", "write_run_metadata"]

_PACKAGES = ("bayes-home", "jax", "jaxlib", "numpyro", "arviz", "numpy", "scipy", "matplotlib")


def _git_revision() -> str | None:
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
        "git_revision": _git_revision(),
        "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
    }


def write_run_metadata(path: Path, record: dict[str, Any]) -> None:
    """Write the record as JSON atomically."""
    atomic_write(path, json.dumps(record, indent=2).encode())
