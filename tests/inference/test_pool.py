"""Pool JSON: round trips, the exact format, clear errors, atomic writes."""

import copy
import json

import numpy as np
import pytest

from inference import Pool, load_pool, pool_from_dict, pool_to_dict, save_pool
from models import Preferences

DOCUMENT = {
    "occupants": [
        {
            "name": "a",
            "temperature": {"mean": [26.0, 24.0, 22.0], "std": [1.0, 0.8, 1.2]},
            "humidity": {"mean": [50.0, 50.0, 45.0], "std": [2.0, 1.5, 2.5]},
        },
        {
            "name": "b",
            "temperature": {"mean": [25.0, 23.5, 21.0], "std": [0.9, 1.0, 0.7]},
            "humidity": {"mean": [52.0, 48.0, 45.0], "std": [1.8, 2.0, 1.2]},
        },
    ]
}


def test_round_trip_and_layout(tmp_path):
    pool = pool_from_dict(DOCUMENT)
    assert pool.names == ("a", "b")
    assert pool.preferences.mean.shape == (2, 3, 2)
    assert float(pool.preferences.mean[1, 2, 0]) == 21.0  # occupant b, activity 2, temperature
    assert float(pool.preferences.std[0, 1, 1]) == 1.5  # occupant a, activity 1, humidity
    path = tmp_path / "pool.json"
    save_pool(pool, path)
    assert json.loads(path.read_text()) == DOCUMENT
    loaded = load_pool(path)
    assert loaded.names == pool.names
    np.testing.assert_array_equal(np.asarray(loaded.preferences.mean), pool.preferences.mean)
    assert [p.name for p in tmp_path.iterdir()] == ["pool.json"]  # no temporary file left


def test_4d_pool():
    document = {
        "occupants": [
            {
                "name": "solo",
                "temperature": {"mean": [24.0], "std": [1.0]},
                "humidity": {"mean": [50.0], "std": [2.0]},
            }
        ]
    }
    pool = pool_from_dict(document)
    assert pool.preferences.mean.shape == (1, 1, 2)
    assert pool_to_dict(pool) == document


def broken(change):
    document = copy.deepcopy(DOCUMENT)
    change(document)
    return document


def lengths(n):
    """Every list of occupant 'a' with ``n`` values."""

    def change(document):
        for variable in ("temperature", "humidity"):
            block = document["occupants"][0][variable]
            for statistic in ("mean", "std"):
                block[statistic] = [block[statistic][0]] * n

    return broken(change)


def setting(variable, statistic, value):
    """Occupant 'a' with its first ``variable.statistic`` set to ``value``."""
    return broken(lambda d: d["occupants"][0][variable][statistic].__setitem__(0, value))


@pytest.mark.parametrize(
    ("document", "message"),
    [
        ([], "list 'occupants'"),
        ({"people": []}, "list 'occupants'"),
        ({"occupants": []}, "empty"),
        (broken(lambda d: d["occupants"][1].pop("humidity")), "'b'.*'humidity'"),
        (broken(lambda d: d["occupants"][0]["temperature"].pop("std")), "'a'.*temperature.std"),
        (broken(lambda d: d["occupants"][1]["humidity"]["std"].__setitem__(1, 0.0)), "'b'.*std"),
        (broken(lambda d: d["occupants"][0]["humidity"]["std"].__setitem__(0, -1)), "> 0"),
        (broken(lambda d: d["occupants"][0]["humidity"]["mean"].pop()), "lengths \\[3, 3, 2, 3\\]"),
        (broken(lambda d: d["occupants"][1].__setitem__("name", "a")), "duplicate name 'a'"),
        # Case 3: only 1 (4d) or 3 (12d) values per list.
        (lengths(2), r"lengths \[2, 2, 2, 2\]; .*\(3 for 12d, 1 for 4d\)"),
        (lengths(4), r"lengths \[4, 4, 4, 4\]"),
        # Case 2: a std that overflows float32, or means outside the physical range.
        (setting("temperature", "std", 1e300), r"'a'.*temperature.std.*at most 120 °C"),
        (setting("humidity", "std", 101.0), r"humidity.std.*at most 100 %RH"),
        (setting("temperature", "mean", 502.9), r"temperature.mean=.*allowed -50..70 °C"),
        (setting("humidity", "mean", -0.5), r"humidity.mean=.*allowed 0..100 %RH"),
        (setting("humidity", "mean", 10**400), "expected finite numbers"),
        (broken(lambda d: d["occupants"][1].__setitem__("name", 3)), "occupant #1: 'name'=3"),
        (
            broken(lambda d: d["occupants"][0]["temperature"]["mean"].__setitem__(0, "hot")),
            "finite",
        ),
        (
            broken(
                lambda d: d["occupants"][1].update(
                    temperature={"mean": [1.0], "std": [1.0]},
                    humidity={"mean": [1.0], "std": [1.0]},
                )
            ),
            "different numbers of activities",
        ),
    ],
)
def test_malformed_pools(document, message):
    with pytest.raises(ValueError, match=message):
        pool_from_dict(document)


def test_malformed_json_file(tmp_path):
    path = tmp_path / "pool.json"
    path.write_text('{"occupants": [')
    with pytest.raises(ValueError, match="malformed JSON"):
        load_pool(path)


def test_failed_save_keeps_existing_file(tmp_path):
    path = tmp_path / "pool.json"
    save_pool(pool_from_dict(DOCUMENT), path)
    before = path.read_text()
    mismatched = Pool(names=("a",), preferences=pool_from_dict(DOCUMENT).preferences)
    with pytest.raises(ValueError, match="1 names for 2 occupants"):
        save_pool(mismatched, path)
    invalid = Pool(
        names=("a", "b"),
        preferences=Preferences(mean=np.zeros((2, 3, 2)), std=np.zeros((2, 3, 2))),
    )
    with pytest.raises(ValueError, match="std"):
        save_pool(invalid, path)
    assert path.read_text() == before
    assert [p.name for p in tmp_path.iterdir()] == ["pool.json"]


def test_a_pool_file_that_is_not_utf8_is_malformed(tmp_path):
    path = tmp_path / "pool.json"
    path.write_bytes(b'{"occupants": "\xff"}')
    with pytest.raises(ValueError, match="malformed JSON"):
        load_pool(path)
