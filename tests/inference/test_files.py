"""Atomic writes (modes, symlinks, failures) and the early checks of output paths."""

import os
import stat

import pytest

from inference import files
from inference.files import atomic_write, check_output_file, check_output_folder


def _mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


@pytest.fixture
def umask_022():
    previous = os.umask(0o022)
    yield
    os.umask(previous)


def test_a_new_file_gets_the_mode_of_a_plain_open(tmp_path, umask_022):
    atomic_write(tmp_path / "new.txt", b"data")
    with open(tmp_path / "plain.txt", "w") as stream:
        stream.write("data")
    assert _mode(tmp_path / "new.txt") == _mode(tmp_path / "plain.txt") == 0o644
    os.umask(0o077)
    atomic_write(tmp_path / "private.txt", b"data")
    assert _mode(tmp_path / "private.txt") == 0o600


def test_replacing_a_file_keeps_its_mode(tmp_path, umask_022):
    path = tmp_path / "out.txt"
    path.write_bytes(b"old")
    for mode in (0o640, 0o664, 0o444):  # narrower, wider than a new file's; read-only
        path.chmod(mode)
        atomic_write(path, b"new")
        assert _mode(path) == mode and path.read_bytes() == b"new"


def test_a_symlink_is_followed_and_its_target_replaced(tmp_path, umask_022):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    target = elsewhere / "real.txt"
    target.write_bytes(b"old")
    target.chmod(0o640)
    link = tmp_path / "link.txt"
    link.symlink_to(target)
    atomic_write(link, b"new")
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert target.read_bytes() == b"new" and _mode(target) == 0o640
    assert sorted(p.name for p in elsewhere.iterdir()) == ["real.txt"]  # no temporary left
    dangling = tmp_path / "dangling.txt"
    dangling.symlink_to(elsewhere / "created.txt")
    atomic_write(dangling, b"made")
    assert dangling.is_symlink() and (elsewhere / "created.txt").read_bytes() == b"made"


def test_a_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path, monkeypatch):
    path = tmp_path / "out.txt"
    path.write_bytes(b"old")

    def broken_replace(source, destination):
        raise OSError("disk full")

    monkeypatch.setattr(files.os, "replace", broken_replace)
    with pytest.raises(OSError, match="disk full"):
        atomic_write(path, b"new")
    assert path.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.txt"]


def test_missing_folders_are_created(tmp_path):
    atomic_write(tmp_path / "a" / "b" / "out.txt", b"data")
    assert (tmp_path / "a" / "b" / "out.txt").read_bytes() == b"data"


def test_output_folder_checks(tmp_path):
    check_output_folder(tmp_path / "new" / "deeper", "--out")  # can be created
    check_output_folder(tmp_path, "--out", files=["absent.csv"])
    regular = tmp_path / "file"
    regular.write_text("x")
    with pytest.raises(ValueError, match=r"^--out .*file: it exists and is not a folder"):
        check_output_folder(regular, "--out")
    with pytest.raises(ValueError, match=r"^--out .*file/sub: .*file exists and is not a folder"):
        check_output_folder(regular / "sub", "--out")
    (tmp_path / "summary.csv").mkdir()
    with pytest.raises(ValueError, match=r"summary\.csv is a folder; it must be a file or absent"):
        check_output_folder(tmp_path, "--out", files=["summary.csv"])


def test_output_file_checks(tmp_path):
    check_output_file(tmp_path / "new" / "log.csv", "--log")
    with pytest.raises(ValueError, match=r"^--log .*: is a folder; give a file name"):
        check_output_file(tmp_path, "--log")
    regular = tmp_path / "file"
    regular.write_text("x")
    with pytest.raises(
        ValueError, match=r"^--log .*file/x\.csv: .*file exists and is not a folder"
    ):
        check_output_file(regular / "x.csv", "--log")


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_an_unwritable_folder_is_refused(tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        with pytest.raises(ValueError, match=r"the folder .*locked is not writable"):
            check_output_folder(locked / "out", "--out")
        with pytest.raises(ValueError, match=r"the folder .*locked is not writable"):
            check_output_file(locked / "log.csv", "--log")
    finally:
        locked.chmod(0o700)
