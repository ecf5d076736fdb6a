"""Step log CSV: round trip, validation on write and read, conversion to an episode batch."""

import csv

import numpy as np
import pytest

from bayes_home.steplog import (
    OCCUPANT_ACTIONS,
    SHS_ACTIONS,
    STEP_LOG_COLUMNS,
    StepLog,
    read_step_log,
    step_log_to_episodes,
    write_step_log,
)


def _columns(n_rows: int = 6) -> dict[str, list]:
    """A small, consistent log: two episodes of three steps, actions as codes."""
    occupant_action = [0, 2, 1, 0, 0, 5][:n_rows]
    return {
        "episode": [0, 0, 0, 1, 1, 1][:n_rows],
        "step": [0, 1, 2, 0, 1, 2][:n_rows],
        "occupant": ["a", "a", "a", "b", "b", "b"][:n_rows],
        "activity": [0, 0, 1, 2, 2, 1][:n_rows],
        "temperature": [26.0, 26.0, 27.0, 22.0, 21.5, 23.0][:n_rows],
        "humidity": [50.0, 50.0, 55.0, 45.0, 45.0, 40.0][:n_rows],
        "occupant_action": occupant_action,
        "shs_action": [4, 0, 4, 1, 4, 3][:n_rows],
        "valid": [int(code in (0, 1)) for code in occupant_action],
        "reward": [0.0, -1.0, -3.0, 5.0, 0.0, -1.0][:n_rows],
    }


def _write_rows(path, header, rows):
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(header)
        writer.writerows(rows)


def test_round_trip_keeps_every_column(tmp_path):
    columns = _columns()
    path = tmp_path / "log.csv"
    write_step_log(path, columns)
    with path.open() as handle:
        assert handle.readline().strip() == ",".join(STEP_LOG_COLUMNS)
    log = read_step_log(path)
    assert log.columns == STEP_LOG_COLUMNS
    assert log.skipped_rows == 0
    np.testing.assert_array_equal(log.episode, columns["episode"])
    np.testing.assert_array_equal(log.step, columns["step"])
    np.testing.assert_array_equal(log.occupant, columns["occupant"])
    np.testing.assert_array_equal(log.activity, columns["activity"])
    np.testing.assert_array_equal(log.temperature, columns["temperature"])
    np.testing.assert_array_equal(log.humidity, columns["humidity"])
    np.testing.assert_array_equal(log.occupant_action, columns["occupant_action"])
    np.testing.assert_array_equal(log.shs_action, columns["shs_action"])
    np.testing.assert_array_equal(log.valid, np.array(columns["valid"], dtype=bool))
    np.testing.assert_array_equal(log.reward, columns["reward"])


def test_action_names_and_codes_write_the_same_file(tmp_path):
    by_code = _columns()
    by_name = dict(by_code)
    by_name["occupant_action"] = [OCCUPANT_ACTIONS[code] for code in by_code["occupant_action"]]
    by_name["shs_action"] = [SHS_ACTIONS[code] for code in by_code["shs_action"]]
    write_step_log(tmp_path / "codes.csv", by_code)
    write_step_log(tmp_path / "names.csv", by_name)
    text = (tmp_path / "names.csv").read_text()
    assert text == (tmp_path / "codes.csv").read_text()
    assert "continue" in text and "incT" in text


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"activity": [0, 0, 3, 2, 2, 1]}, "activity: row 2 has value 3"),
        ({"reward": [0.0] * 5}, "lengths differ"),
        ({"occupant_action": [0, 2, 1, 0, 0, 6]}, "occupant_action: row 5"),
        ({"shs_action": ["incT", "up", "none", "none", "none", "none"]}, "'up'"),
        ({"valid": [1, 1, 1, 1, 1, 0]}, "valid: row 1 has valid=1"),
        ({"episode": [0, 0, 0, -1, 1, 1]}, "episode: row 3"),
        ({"reward": [0.0, float("nan"), 0.0, 0.0, 0.0, 0.0]}, "reward: row 1"),
    ],
)
def test_write_rejects_bad_columns_and_leaves_old_file(tmp_path, change, message):
    path = tmp_path / "log.csv"
    write_step_log(path, _columns())
    before = path.read_text()
    with pytest.raises(ValueError, match=message):
        write_step_log(path, {**_columns(), **change})
    assert path.read_text() == before
    assert [p.name for p in tmp_path.iterdir()] == ["log.csv"]  # no temp file left behind


def test_write_requires_every_column(tmp_path):
    columns = _columns()
    del columns["reward"]
    with pytest.raises(ValueError, match="missing reward"):
        write_step_log(tmp_path / "log.csv", columns)
    assert not (tmp_path / "log.csv").exists()


def test_missing_readings_are_skipped_and_counted(tmp_path):
    columns = _columns()
    columns["temperature"][1] = float("nan")  # written as an empty field
    path = tmp_path / "log.csv"
    write_step_log(path, columns)
    text = path.read_text().replace("22,45", "nan,45")  # a literal NaN in row 3
    path.write_text(text)
    log = read_step_log(path)
    assert log.skipped_rows == 2
    np.testing.assert_array_equal(log.episode, [0, 0, 1, 1])
    np.testing.assert_array_equal(log.temperature, [26.0, 27.0, 21.5, 23.0])


def test_only_required_columns_are_needed(tmp_path):
    path = tmp_path / "log.csv"
    _write_rows(
        path,
        ["humidity", "activity", "episode", "temperature"],  # any order
        [[50, 0, 0, 26], [45, 2, 0, 22.5], [40, 1, 3, 23]],
    )
    log = read_step_log(path)
    assert log.columns == ("episode", "activity", "temperature", "humidity")
    assert log.occupant is None and log.step is None
    assert log.valid.all()  # no valid column: every row is an observation
    episodes, episode_ids, labels = step_log_to_episodes(log)
    assert labels is None
    np.testing.assert_array_equal(episode_ids, [0, 3])
    np.testing.assert_array_equal(np.asarray(episodes.mask).sum(axis=1), [2, 1])


def test_missing_required_column_names_it_and_lists_found(tmp_path):
    path = tmp_path / "log.csv"
    _write_rows(path, ["episode", "activity", "temp", "humidity"], [[0, 0, 26, 50]])
    with pytest.raises(ValueError, match=r"missing column\(s\) temperature.*found: episode, "):
        read_step_log(path)


@pytest.mark.parametrize(
    ("row", "message"),
    [
        ([0, 3, 26, 50], "activity: line 3 has 3; allowed are 0..2"),
        ([0, -1, 26, 50], "activity: line 3 has -1"),
        (["x", 0, 26, 50], "episode: line 3 has 'x'"),
        ([0, 0, "warm", 50], "temperature: line 3 has 'warm'"),
        ([0, 0, 26, "inf"], r"humidity: line 3 has 'inf'; allowed 0..100 %RH"),
        # Case 2: float32 overflow and physically absurd readings are refused, naming the line.
        ([0, 0, "1e308", 50], r"temperature: line 3 has '1e308'; allowed -50..70 °C"),
        ([0, 0, 500, 50], r"temperature: line 3 has '500'; allowed -50..70"),
        ([0, 0, -60, 50], r"temperature: line 3 has '-60'"),
        ([0, 0, 26, 150], r"humidity: line 3 has '150'; allowed 0..100 %RH"),
        ([0, 0, 26, -1], r"humidity: line 3 has '-1'"),
        (["1" + "0" * 30, 0, 26, 50], "episode: line 3 has '1000"),
        # Case 8: a ragged row is named with its field count.
        ([0, 0, 26], "line 3: 3 field.s. but the header has 4"),
        ([0, 0, 26, 50, 7], "line 3: 5 field.s. but the header has 4"),
    ],
)
def test_read_rejects_malformed_rows(tmp_path, row, message):
    path = tmp_path / "log.csv"
    _write_rows(path, ["episode", "activity", "temperature", "humidity"], [[0, 0, 26, 50], row])
    with pytest.raises(ValueError, match=message):
        read_step_log(path)


def test_missing_file_raises_file_not_found(tmp_path):
    with pytest.raises(FileNotFoundError):
        read_step_log(tmp_path / "absent.csv")


def test_episodes_hold_valid_observations_in_step_order(tmp_path):
    columns = _columns()
    order = [5, 2, 0, 3, 1, 4]  # shuffle the rows; the step column restores the order
    shuffled = {name: [values[i] for i in order] for name, values in columns.items()}
    path = tmp_path / "log.csv"
    write_step_log(path, shuffled)
    episodes, episode_ids, labels = step_log_to_episodes(read_step_log(path))
    np.testing.assert_array_equal(episode_ids, [0, 1])
    assert labels == ("a", "b")
    mask = np.asarray(episodes.mask)
    # Valid rows (continue/leave): episode 0 steps 0, 2; episode 1 steps 0, 1.
    np.testing.assert_array_equal(mask.sum(axis=1), [2, 2])
    np.testing.assert_array_equal(np.asarray(episodes.temperature)[mask], [26.0, 27.0, 22.0, 21.5])
    np.testing.assert_array_equal(np.asarray(episodes.humidity)[mask], [50.0, 55.0, 45.0, 45.0])
    np.testing.assert_array_equal(np.asarray(episodes.activity)[mask], [0, 1, 2, 2])


def test_episode_without_usable_observation_is_named(tmp_path):
    columns = _columns()
    columns["temperature"][3:] = [float("nan")] * 3  # episode 1 loses every reading
    path = tmp_path / "log.csv"
    write_step_log(path, columns)
    with pytest.raises(ValueError, match="episode 1: no usable observation"):
        step_log_to_episodes(read_step_log(path))


def test_episode_with_two_occupants_is_rejected(tmp_path):
    columns = _columns()
    columns["occupant"][4] = "c"
    path = tmp_path / "log.csv"
    write_step_log(path, columns)
    with pytest.raises(ValueError, match=r"episode 1 has several occupants \(b, c\)"):
        step_log_to_episodes(read_step_log(path))


def test_readings_outside_the_model_range_are_kept_and_counted(tmp_path):
    """Case 2: -25 °C or 80 %RH is possible in a real home, but outside what the model is for."""
    path = tmp_path / "log.csv"
    rows = [[0, 0, 26, 50], [0, 0, -25, 50], [0, 0, 35, 80], [0, 0, 24, 20]]
    _write_rows(path, ["episode", "activity", "temperature", "humidity"], rows)
    log = read_step_log(path)
    assert log.n_rows == 4
    assert log.notes == (
        "temperature: 2 reading(s) outside 10..30 °C, the range the comfort model is meant for "
        "(first: line 3, -25); kept",
        "humidity: 2 reading(s) outside 30..70 %RH, the range the comfort model is meant for "
        "(first: line 4, 80); kept",
    )


def test_a_duplicated_column_is_refused_naming_it(tmp_path):
    path = tmp_path / "log.csv"
    _write_rows(path, ["episode", "activity", "temperature", "humidity", "humidity"], [[0] * 5])
    with pytest.raises(ValueError, match="column.s. humidity appear more than once"):
        read_step_log(path)


def test_a_utf8_byte_order_mark_is_accepted(tmp_path):
    path = tmp_path / "log.csv"
    path.write_bytes(b"\xef\xbb\xbfepisode,activity,temperature,humidity\r\n0,1,26,50\r\n")
    log = read_step_log(path)
    np.testing.assert_array_equal(log.episode, [0])
    np.testing.assert_array_equal(log.activity, [1])


def test_a_header_without_rows_is_refused(tmp_path):
    path = tmp_path / "log.csv"
    _write_rows(path, ["episode", "activity", "temperature", "humidity"], [])
    with pytest.raises(ValueError, match="log.csv: no rows after the header"):
        read_step_log(path)


def test_text_that_is_not_utf8_is_refused(tmp_path):
    path = tmp_path / "log.csv"
    path.write_bytes(b"episode,activity,temperature,humidity\n0,0,\xff,50\n")
    with pytest.raises(ValueError, match="log.csv: not UTF-8 text"):
        read_step_log(path)


def _episode_log(tmp_path, episode_rows: int, n_episodes: int):
    """A log of ``n_episodes`` episodes of ``episode_rows`` rows, written in reverse step order."""
    n = episode_rows * n_episodes
    episode = np.arange(n) // episode_rows
    step = episode_rows - 1 - np.arange(n) % episode_rows
    path = tmp_path / "log.csv"
    rows = [
        [e, s, "ab"[e % 2], s % 3, 20 + 0.25 * (i % 40), 50]
        for i, (e, s) in enumerate(zip(episode, step, strict=True))
    ]
    _write_rows(path, ["episode", "step", "occupant", "activity", "temperature", "humidity"], rows)
    return read_step_log(path)


def test_episodes_match_a_loop_over_episodes(tmp_path):
    """Case 12: the one-pass padding equals the per-episode loop it replaced."""
    log = _episode_log(tmp_path, 3, 4)
    episodes, ids, labels = step_log_to_episodes(log)
    assert labels == ("a", "b", "a", "b")
    for index, episode in enumerate(ids):
        rows = np.flatnonzero(log.episode == episode)
        rows = rows[np.argsort(log.step[rows])]
        np.testing.assert_array_equal(
            np.asarray(episodes.temperature)[index], log.temperature[rows]
        )
        np.testing.assert_array_equal(np.asarray(episodes.activity)[index], log.activity[rows])


def test_episodes_take_linear_time():
    """Case 12: 20,000 two-row episodes are padded in well under a second (the loop over
    episodes took about 20 s); 1 s leaves room for a loaded machine."""
    import time

    n = 40_000
    episode = np.arange(n) // 2
    log = StepLog(
        episode=episode,
        activity=np.zeros(n, dtype=np.int32),
        temperature=np.full(n, 24.0),
        humidity=np.full(n, 50.0),
        valid=np.ones(n, dtype=bool),
        step=np.arange(n) % 2,
        occupant=np.array(["ab"[e % 2] for e in episode], dtype=object),
        occupant_action=None,
        shs_action=None,
        reward=None,
        columns=("episode", "step", "occupant", "activity", "temperature", "humidity"),
        episodes_seen=np.arange(n // 2),
        skipped_rows=0,
    )
    start = time.perf_counter()
    episodes, _, labels = step_log_to_episodes(log)
    assert time.perf_counter() - start < 1.0
    assert np.asarray(episodes.mask).shape == (n // 2, 2) and len(labels) == n // 2


def test_errors_name_the_file_line_after_blank_lines(tmp_path):
    path = tmp_path / "log.csv"
    path.write_text("episode,activity,temperature,humidity\n0,0,26,50\n\n\n0,0,26,150\n")
    with pytest.raises(ValueError, match="humidity: line 5 has '150'"):
        read_step_log(path)
