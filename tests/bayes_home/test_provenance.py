"""Run records: a step log and its record are replaced as one unit (issue 12 case 5)."""

import json
import os
import signal

import pytest

import bayes_home.provenance as provenance
from bayes_home.provenance import LogWithRecord, record_describes_log


@pytest.fixture
def old_pair(tmp_path):
    log, record = tmp_path / "steps.csv", tmp_path / "steps.run.json"
    with LogWithRecord(log, record) as unit:
        unit.write(b"old log\n")
        unit.commit({"run": "old"})
    return log, record


def test_commit_writes_both_with_the_log_hash(old_pair):
    log, record = old_pair
    assert record_describes_log(record, log)
    assert json.loads(record.read_text())["log"]["bytes"] == len(b"old log\n")
    assert sorted(p.name for p in log.parent.iterdir()) == ["steps.csv", "steps.run.json"]


def test_an_error_before_commit_leaves_the_old_pair_and_no_temporaries(old_pair):
    log, record = old_pair
    before = (log.read_bytes(), record.read_bytes())
    with pytest.raises(KeyboardInterrupt), LogWithRecord(log, record) as unit:
        unit.write(b"new log, half written")
        raise KeyboardInterrupt
    assert (log.read_bytes(), record.read_bytes()) == before
    assert sorted(p.name for p in log.parent.iterdir()) == ["steps.csv", "steps.run.json"]


def test_ctrl_c_during_the_renames_is_held_until_both_are_in_place(old_pair, monkeypatch):
    log, record = old_pair
    real_replace = os.replace

    def replace_then_interrupt(source, target):
        real_replace(source, target)
        os.kill(os.getpid(), signal.SIGINT)  # delivered between the two renames

    monkeypatch.setattr(provenance.os, "replace", replace_then_interrupt)
    with pytest.raises(KeyboardInterrupt), LogWithRecord(log, record) as unit:
        unit.write(b"new log\n")
        unit.commit({"run": "new"})
    assert log.read_bytes() == b"new log\n" and json.loads(record.read_text())["run"] == "new"
    assert record_describes_log(record, log)


def test_a_hard_stop_between_renames_never_leaves_the_new_log_beside_the_old_record(
    old_pair, monkeypatch
):
    log, record = old_pair
    real_replace, calls = os.replace, []

    def replace_log_then_die(source, target):
        calls.append(target)
        if len(calls) == 2:
            raise SystemExit("killed")  # stands for SIGKILL after the log's rename
        real_replace(source, target)

    monkeypatch.setattr(provenance.os, "replace", replace_log_then_die)
    with pytest.raises(SystemExit), LogWithRecord(log, record) as unit:
        unit.write(b"new log\n")
        unit.commit({"run": "new"})
    assert log.read_bytes() == b"new log\n" and not record.exists()
    assert not record_describes_log(record, log)


def test_a_changed_log_no_longer_matches_its_record(old_pair):
    log, record = old_pair
    log.write_bytes(b"edited\n")
    assert not record_describes_log(record, log)
