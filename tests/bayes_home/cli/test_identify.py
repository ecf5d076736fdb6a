"""``bayes-home identify`` and ``bayes-home fit-pool`` on logs drawn from known preferences."""

import json

import numpy as np
import pytest
from scipy.special import softmax
from scipy.stats import norm

from bayes_home.cli import main
from bayes_home.steplog import write_step_log
from inference import Pool, load_pool, save_pool
from models import validated_preferences
from tests.bayes_home.cli.model_logs import (
    STRANGER_MEAN,
    TRUE_MEAN,
    TRUE_STD,
    model_log_columns,
)

LABELS = [0, 1, 0, 1, 1, 0]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """A pool of the true a, b and a log of six of their episodes plus one stranger's.

    About 32 valid readings per activity, as a trained occupant gives (SPEC section 3): fewer
    make the paper's JSD rule call known occupants new at tau = 0.13.
    """
    folder = tmp_path_factory.mktemp("identify")
    mean = np.concatenate([TRUE_MEAN, STRANGER_MEAN[None]])
    std = np.concatenate([TRUE_STD, TRUE_STD[:1]])
    columns = model_log_columns(
        1, mean, std, LABELS + [2], ("a", "b", "stranger"), 40, invalid_fraction=0.2
    )
    write_step_log(folder / "log.csv", columns)
    save_pool(Pool(("a", "b"), validated_preferences(TRUE_MEAN, TRUE_STD)), folder / "pool.json")
    return folder, columns


def _run(capsys, argv: list[str]) -> tuple[int, str, str]:
    code = main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _plugin_belief(columns: dict[str, list], episode: int) -> np.ndarray:
    """Independent reference: softmax of the summed scipy Gaussian log densities."""
    rows = [
        i
        for i, e in enumerate(columns["episode"])
        if e == episode and columns["valid"][i] and np.isfinite(columns["temperature"][i])
    ]
    activity = np.array(columns["activity"])[rows]
    readings = np.stack(
        [np.array(columns["temperature"])[rows], np.array(columns["humidity"])[rows]], -1
    )
    log_likelihood = norm.logpdf(readings[None], TRUE_MEAN[:, activity], TRUE_STD[:, activity])
    return softmax(log_likelihood.sum((1, 2)))


@pytest.mark.parametrize("rule", ["bayes", "jsd"])
@pytest.mark.parametrize("likelihood", ["plugin", "conjugate"])
def test_identify_json_names_every_episode(files, capsys, rule, likelihood):
    folder, columns = files
    argv = ["identify", "--pool", str(folder / "pool.json"), str(folder / "log.csv"), "--json"]
    code, out, _ = _run(capsys, argv + ["--rule", rule, "--likelihood", likelihood])
    assert code == 0
    document = json.loads(out)
    assert list(document) == ["episodes"]
    episodes = document["episodes"]
    assert [entry["episode"] for entry in episodes] == list(range(7))
    for entry in episodes:
        assert list(entry) == ["episode", "belief", "identified", "new_occupant", "score"]
        assert list(entry["belief"]) == ["a", "b"]
        assert sum(entry["belief"].values()) == pytest.approx(1.0, abs=1e-5)  # float32 sums
        assert isinstance(entry["new_occupant"], bool) and isinstance(entry["score"], float)
    known, stranger = episodes[:6], episodes[6]
    assert [entry["identified"] for entry in known] == [("a", "b")[label] for label in LABELS]
    assert not any(entry["new_occupant"] for entry in known)
    assert stranger["new_occupant"]
    assert stranger["score"] > max(entry["score"] for entry in known)


def test_plugin_belief_matches_scipy_reference(files, capsys):
    folder, columns = files
    argv = ["identify", "--pool", str(folder / "pool.json"), str(folder / "log.csv"), "--json"]
    _, out, _ = _run(capsys, argv)
    for entry in json.loads(out)["episodes"][:6]:
        expected = _plugin_belief(columns, entry["episode"])
        # float32 log-likelihood sums of ~50 terms: about 1e-5 relative, beliefs near 0 or 1
        np.testing.assert_allclose(list(entry["belief"].values()), expected, atol=1e-4)


def test_missing_readings_are_skipped(files, capsys, tmp_path):
    folder, columns = files
    holes = {name: list(values) for name, values in columns.items()}
    rows = [3, 10, 40, 41]
    for row in rows:
        holes["temperature" if row % 2 else "humidity"][row] = float("nan")
    trimmed = {
        name: [v for i, v in enumerate(values) if i not in rows] for name, values in holes.items()
    }
    write_step_log(tmp_path / "holes.csv", holes)
    write_step_log(tmp_path / "trimmed.csv", trimmed)
    results = []
    for name in ("holes.csv", "trimmed.csv"):
        code, out, _ = _run(
            capsys,
            ["identify", "--pool", str(folder / "pool.json"), str(tmp_path / name), "--json"],
        )
        assert code == 0
        results.append(json.loads(out))
    assert results[0] == results[1]
    _, table, _ = _run(
        capsys, ["identify", "--pool", str(folder / "pool.json"), str(tmp_path / "holes.csv")]
    )
    assert "skipped 4 row(s)" in table
    assert "identified correctly 6/6" in table


# Readings on the home's grid: T to whole °C, H to 5 %RH steps (an sd of 4 %RH spreads them over
# a few steps, so the log's values show the grid).
GRID_STD = np.broadcast_to(np.array([0.7, 4.0]), TRUE_MEAN.shape)


@pytest.fixture(scope="module")
def grid_files(tmp_path_factory):
    """A log of six episodes of a and b whose readings lie on the home's grid, and their pool."""
    folder = tmp_path_factory.mktemp("identify_grid")
    columns = model_log_columns(3, TRUE_MEAN, GRID_STD, LABELS, ("a", "b"), 40)
    columns["temperature"] = np.round(columns["temperature"]).tolist()
    columns["humidity"] = (5 * np.round(np.asarray(columns["humidity"]) / 5)).tolist()
    write_step_log(folder / "log.csv", columns)
    save_pool(Pool(("a", "b"), validated_preferences(TRUE_MEAN, GRID_STD)), folder / "pool.json")
    return folder, columns


def _grid_belief(columns: dict[str, list], episode: int) -> np.ndarray:
    """Independent reference: softmax of summed log cell probabilities, each Gaussian integrated
    over its reading's grid cell, the log's end cells open to ±infinity (scipy)."""
    rows = [i for i, e in enumerate(columns["episode"]) if e == episode]
    activity = np.array(columns["activity"])[rows]
    log_likelihood = 0.0
    for variable, name, step in ((0, "temperature", 1.0), (1, "humidity", 5.0)):
        every = np.asarray(columns[name])
        values = every[rows][None]
        low = np.where(values == every.min(), -np.inf, values - step / 2)
        high = np.where(values == every.max(), np.inf, values + step / 2)
        mean = TRUE_MEAN[:, activity, variable]
        std = GRID_STD[:, activity, variable]
        cell = norm.cdf(high, mean, std) - norm.cdf(low, mean, std)
        log_likelihood = log_likelihood + np.log(cell).sum(axis=1)
    return softmax(log_likelihood)


def test_identify_gives_grid_readings_their_cells_likelihood(grid_files, capsys):
    folder, columns = grid_files
    argv = ["identify", "--pool", str(folder / "pool.json"), str(folder / "log.csv")]
    argv += ["--readings", "auto"]
    _, out, _ = _run(capsys, [*argv, "--json"])
    for entry in json.loads(out)["episodes"]:
        expected = _grid_belief(columns, entry["episode"])
        # float32 sums of ~240 log cell probabilities: about 1e-5 relative
        np.testing.assert_allclose(list(entry["belief"].values()), expected, atol=1e-4)
    _, table, _ = _run(capsys, argv)
    assert "readings: on a grid of 1 °C and 5 %RH, found in the log's values" in table
    assert "identified correctly 6/6" in table


def test_identify_keeps_gaussian_densities_unless_asked_for_the_grid(grid_files, capsys):
    folder, columns = grid_files
    argv = ["identify", "--pool", str(folder / "pool.json"), str(folder / "log.csv"), "--json"]
    continuous = json.loads(_run(capsys, argv)[1])
    assert continuous == json.loads(_run(capsys, [*argv, "--readings", "continuous"])[1])
    assert continuous != json.loads(_run(capsys, [*argv, "--readings", "grid"])[1])
    rows = np.asarray(columns["episode"]) == 0
    readings = np.stack([np.asarray(columns[n])[rows] for n in ("temperature", "humidity")], -1)
    activity = np.asarray(columns["activity"])[rows]
    log_density = norm.logpdf(readings[None], TRUE_MEAN[:, activity], GRID_STD[:, activity])
    np.testing.assert_allclose(  # float32 sums, as above
        list(continuous["episodes"][0]["belief"].values()),
        softmax(log_density.sum((1, 2))),
        atol=1e-4,
    )


def test_identify_readings_grid_on_a_continuous_log_names_the_problem(files, capsys):
    folder, _ = files
    argv = ["identify", "--pool", str(folder / "pool.json"), str(folder / "log.csv")]
    code, out, err = _run(capsys, [*argv, "--readings", "grid"])
    assert code == 2 and out == ""
    assert "--readings grid: the log has no run record naming its home's grid" in err
    _, table, _ = _run(capsys, [*argv, "--readings", "auto"])
    assert "readings: continuous, Gaussian densities (no grid in the log)" in table
    _, table, _ = _run(capsys, argv)
    assert "readings: continuous, Gaussian densities (--readings continuous)" in table


_LOG_HEADER = "episode,activity,temperature,humidity\n"


def _bad_pool_text(std_temperature: float, n_values: int = 3) -> str:
    entry = {
        "name": "a",
        "temperature": {"mean": [26.0, 24.0, 22.0], "std": [std_temperature, 0.7, 0.7]},
        "humidity": {"mean": [50.0, 50.0, 50.0], "std": [1.2, 1.2, 1.2]},
    }
    for block in (entry["temperature"], entry["humidity"]):
        block["mean"], block["std"] = block["mean"][:n_values], block["std"][:n_values]
    return json.dumps({"occupants": [entry]})


@pytest.mark.parametrize(
    ("pool_text", "log_text", "message"),
    [
        ('{"occupants": [', None, "malformed JSON"),
        (_bad_pool_text(0.0), None, "every std must be > 0"),
        (_bad_pool_text(-1.0), None, "every std must be > 0"),
        (None, "episode,activity,temp,humidity\n0,0,26,50\n", "missing column(s) temperature"),
        (None, "episode,activity,temperature,humidity\n0,0,26,50\n0,3,26,50\n", "line 3 has 3"),
        (
            None,
            "episode,activity,temperature,humidity,valid\n0,0,26,50,1\n1,0,26,50,0\n1,1,,50,1\n",
            "episode 1: no usable observation",
        ),
        # Case 2: float32 overflow and absurd readings; a pool std beyond float32.
        (None, _LOG_HEADER + "0,0,1e308,50\n", "temperature: line 2 has '1e308'"),
        (None, _LOG_HEADER + "0,0,26,150\n", "humidity: line 2 has '150'"),
        (_bad_pool_text(1e300), None, "at most 120 °C"),
        # Case 3: two values per activity list.
        (_bad_pool_text(0.7, n_values=2), None, "lengths [2, 2, 2, 2]"),
        # Case 8: CSV faults.
        (None, "episode,activity,temperature,humidity,humidity\n0,0,26,50,50\n", "humidity appear"),
        (None, _LOG_HEADER, "no rows after the header"),
        (None, _LOG_HEADER + "0,0,26\n", "line 2: 3 field(s) but the header has 4"),
    ],
)
def test_identify_bad_input_exits_2_naming_the_problem(
    files, capsys, tmp_path, pool_text, log_text, message
):
    folder, _ = files
    pool, log = folder / "pool.json", folder / "log.csv"
    if pool_text is not None:
        pool = tmp_path / "pool.json"
        pool.write_text(pool_text)
    if log_text is not None:
        log = tmp_path / "log.csv"
        log.write_text(log_text)
    code, out, err = _run(capsys, ["identify", "--pool", str(pool), str(log), "--json"])
    assert code == 2
    assert out == ""
    assert err.startswith("bayes-home identify: error:")
    assert message in err


def test_identify_missing_file_exits_2(files, capsys, tmp_path):
    folder, _ = files
    code, _, err = _run(
        capsys, ["identify", "--pool", str(tmp_path / "absent.json"), str(folder / "log.csv")]
    )
    assert code == 2
    assert (
        err.strip()
        == f"bayes-home identify: error: {tmp_path / 'absent.json'}: No such file or directory"
    )


def test_identify_rejects_bad_tau(files, capsys):
    folder, _ = files
    argv = ["identify", "--pool", str(folder / "pool.json"), str(folder / "log.csv")]
    code, _, err = _run(capsys, argv + ["--rule", "jsd", "--tau", "-0.1"])
    assert code == 2 and "tau=-0.1" in err


def test_identify_help_explains_the_pool(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["identify", "--help"])
    assert exit_info.value.code == 0
    text = capsys.readouterr().out
    assert '{"occupants": [{"name": "a",' in text
    assert "bayes-home identify --pool pool.json log.csv" in text


@pytest.mark.parametrize(("representation", "n_rows"), [("12d", 3), ("4d", 1)])
def test_fit_pool_round_trip(capsys, tmp_path, representation, n_rows):
    steps_per_activity, labels = 40, [0, 1] * 4
    columns = model_log_columns(
        2, TRUE_MEAN, TRUE_STD, labels, ("a", "b"), steps_per_activity, invalid_fraction=0.2
    )
    write_step_log(tmp_path / "log.csv", columns)
    output = tmp_path / "pool.json"
    code, out, _ = _run(
        capsys,
        [
            "fit-pool",
            str(tmp_path / "log.csv"),
            "-o",
            str(output),
            "--representation",
            representation,
        ],
    )
    assert code == 0 and "2 occupants" in out
    pool = load_pool(output)
    assert pool.names == ("a", "b")
    mean, std = np.asarray(pool.preferences.mean), np.asarray(pool.preferences.std)
    assert mean.shape == (2, n_rows, 2)
    if representation == "12d":
        # ~0.8 * 4 * 40 = 128 valid readings per cell: 4 standard errors of a mean (sigma / sqrt n)
        # and of a sd (sigma / sqrt(2 n)) bound the estimation error.
        n_readings = 0.8 * len(labels) / 2 * steps_per_activity
        np.testing.assert_allclose(mean, TRUE_MEAN, atol=4 * TRUE_STD.max() / np.sqrt(n_readings))
        np.testing.assert_allclose(std, TRUE_STD, atol=4 * TRUE_STD.max() / np.sqrt(2 * n_readings))
    else:
        # One row per occupant: the mean over the three activities' readings.
        np.testing.assert_allclose(mean[:, 0], TRUE_MEAN.mean(1), atol=0.2)
        assert np.all(std[:, 0, 0] > TRUE_STD[0, 0, 0])  # the activities' spread adds to sigma_T


def test_fit_pool_needs_the_occupant_column(capsys, tmp_path):
    log = tmp_path / "log.csv"
    log.write_text("episode,activity,temperature,humidity\n0,0,26,50\n")
    output = tmp_path / "pool.json"
    code, _, err = _run(capsys, ["fit-pool", str(log), "-o", str(output)])
    assert code == 2
    assert "no 'occupant' column" in err
    assert not output.exists()


def test_identify_accepts_a_byte_order_mark_and_notes_unusual_readings(files, capsys, tmp_path):
    """Case 8 (BOM) and case 2 (readings outside 10..30 °C kept, counted on stderr)."""
    folder, _ = files
    log = tmp_path / "log.csv"
    log.write_bytes(("\ufeff" + _LOG_HEADER + "0,0,26,50\n0,1,-25,50\n0,2,24,50\n").encode())
    code, out, err = _run(capsys, ["identify", "--pool", str(folder / "pool.json"), str(log)])
    assert code == 0 and "1 episodes" in out
    assert err == (
        "bayes-home identify: note: temperature: 1 reading(s) outside 10..30 °C, the range the "
        "comfort model is meant for (first: line 3, -25); kept\n"
    )


def test_identify_json_writes_null_for_a_score_that_is_not_finite(files, capsys, monkeypatch):
    """Case 8: a non-finite score or belief is JSON null, never the invalid ``Infinity``."""
    import bayes_home.cli.identify as command
    from inference import EpisodeIdentification

    def infinite(pool, episodes, **options):
        n = np.asarray(episodes.mask).shape[0]
        belief = np.full((n, 2), 0.5)
        belief[0] = np.nan
        return EpisodeIdentification(belief, np.zeros(n, int), np.ones(n, bool), np.full(n, np.inf))

    monkeypatch.setattr(command, "identify_episodes", infinite)
    folder, _ = files
    argv = ["identify", "--pool", str(folder / "pool.json"), str(folder / "log.csv"), "--json"]
    code, out, _ = _run(capsys, argv)
    assert code == 0
    document = json.loads(out, parse_constant=lambda name: pytest.fail(f"{name} in JSON"))
    assert document["episodes"][0]["score"] is None
    assert document["episodes"][0]["belief"] == {"a": None, "b": None}
    assert document["episodes"][1]["belief"] == {"a": 0.5, "b": 0.5}


@pytest.mark.parametrize("where", ["folder", "under_a_file"])
def test_fit_pool_refuses_an_unwritable_output_before_reading(capsys, tmp_path, where):
    """Case 4: -o DIRECTORY or a path under a regular file exits 2 before the log is read
    (the log here is absent, so reading it first would report that instead)."""
    output = tmp_path if where == "folder" else tmp_path / "file" / "pool.json"
    (tmp_path / "file").write_text("")
    code, out, err = _run(capsys, ["fit-pool", str(tmp_path / "absent.csv"), "-o", str(output)])
    assert code == 2 and out == ""
    assert err.startswith("bayes-home fit-pool: error: -o/--output ")
    assert "absent.csv" not in err and len(err.splitlines()) == 1
