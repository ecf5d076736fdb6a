"""Configs: the paper's constants, validation messages naming field and value, TOML loading."""

import dataclasses
import re

import numpy as np
import pytest

from bayes_home.config import (
    PAPER_OCCUPANT_TRAINING,
    GridConfig,
    HomeConfig,
    OccupantSpec,
    SimulationConfig,
    TrainingConfig,
    load_config,
    paper_occupant_model,
)


def raises_naming(*parts: str):
    """pytest.raises(ValueError) whose message contains every part, in order."""
    return pytest.raises(ValueError, match=".*".join(re.escape(part) for part in parts))


def test_default_grid_is_the_spec_grid():
    grid = GridConfig()
    # SPEC §1: T 15 … 29 °C by 1, H 30 … 70 %RH by 5, reset at 18 °C, 50 %RH.
    np.testing.assert_array_equal(grid.temperatures, np.arange(15, 30))
    np.testing.assert_array_equal(grid.humidities, np.arange(30, 71, 5))
    assert (grid.n_temperatures, grid.n_humidities) == (15, 9)
    assert grid.reset_index == (3, 4)


def test_paper_occupants_have_the_spec_met():
    # SPEC §3 table (Experiment A).
    expected = {
        "a": (1.00, 1.20, 1.40),
        "b": (1.15, 1.25, 1.45),
        "c": (1.15, 1.22, 1.35),
        "d": (1.15, 1.25, 1.40),
        "e": (1.05, 1.30, 1.45),
    }
    for name, met in expected.items():
        spec = OccupantSpec.paper(name)
        assert (spec.met, spec.clothing, spec.band) == (met, 0.5, 0.25)


@pytest.mark.parametrize(
    ("build", "parts"),
    [
        (lambda: OccupantSpec.paper("z"), ("unknown occupant 'z'", "a, b, c, d, e")),
        (lambda: OccupantSpec("x", met=(1.0, 0.0, 1.4)), ("'x'", "met = (1.0, 0.0, 1.4)")),
        (lambda: OccupantSpec("x", met=(1.0, -1.2, 1.4)), ("'x'", "met", "-1.2", "positive")),
        (lambda: OccupantSpec("x", met=(1.0, 1.2)), ("'x'", "met = (1.0, 1.2)", "exactly 3")),
        (lambda: OccupantSpec("x", met=(1.0, 1.2, 1.3, 1.4)), ("met", "exactly 3")),
        (lambda: OccupantSpec("x", met=(1, 1, 1), band=0.0), ("'x'", "band = 0.0", "positive")),
        (lambda: OccupantSpec("x", met=(1, 1, 1), band=-0.25), ("band = -0.25", "positive")),
        (lambda: OccupantSpec("x", met=(1, 1, 1), clothing=-0.1), ("clothing = -0.1",)),
        (lambda: OccupantSpec("", met=(1, 1, 1)), ("name = ''", "non-empty")),
        (lambda: TrainingConfig(episodes=0), ("training.episodes = 0", "≥ 1")),
        (lambda: TrainingConfig(episodes=-5), ("training.episodes = -5",)),
        (lambda: TrainingConfig(episodes=10.5), ("training.episodes = 10.5",)),
        (lambda: TrainingConfig(learning_rate=0.0), ("training.learning_rate = 0.0", "(0, 1]")),
        (lambda: TrainingConfig(discount_root=1.0), ("training.discount_root = 1.0", "[0, 1)")),
        (lambda: TrainingConfig(chunk_episodes=0), ("training.chunk_episodes = 0",)),
        (
            lambda: TrainingConfig(disturbance_rate=1.5),
            ("training.disturbance_rate = 1.5", "[0, 1]"),
        ),
        (lambda: TrainingConfig(disturbance_rate=-0.1), ("training.disturbance_rate = -0.1",)),
        (lambda: HomeConfig(max_steps=0), ("home.max_steps = 0", "≥ 1")),
        (lambda: HomeConfig(air_speed=-1.0), ("home.air_speed = -1.0",)),
        (lambda: GridConfig(temperature_min=20.0), ("grid.reset_temperature = 18.0", "20.0")),
        (lambda: GridConfig(reset_temperature=18.5), ("grid.reset_temperature = 18.5",)),
        (lambda: GridConfig(reset_humidity=75.0), ("grid.reset_humidity = 75.0", "70.0")),
        (lambda: GridConfig(humidity_step=0.0), ("grid.humidity_step = 0.0", "positive")),
        (lambda: GridConfig(temperature_max=15.0), ("grid.temperature_max = 15.0", "greater")),
        (lambda: GridConfig(temperature_max=29.5), ("grid.temperature_max = 29.5", "whole")),
        (
            lambda: SimulationConfig(occupants=(OccupantSpec.paper("a"), OccupantSpec.paper("a"))),
            ("simulation.occupants = ['a', 'a']", "distinct"),
        ),
        (lambda: SimulationConfig(occupants=()), ("simulation.occupants = ()", "at least one")),
    ],
)
def test_bad_config_names_the_field_and_value(build, parts):
    with raises_naming(*parts):
        build()


def test_configs_are_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        TrainingConfig().episodes = 3


def test_met_is_stored_as_floats():
    assert OccupantSpec("x", met=[1, 2, 3]).met == (1.0, 2.0, 3.0)


def write(tmp_path, text: str):
    path = tmp_path / "home.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_load_config_reads_every_section(tmp_path):
    path = write(
        tmp_path,
        """
        [home]
        max_steps = 150
        shs_applied = false

        [home.grid]
        reset_temperature = 20.0

        [training]
        episodes = 50
        disturbance_rate = 0.1
        felt_comfort_start = false

        [[occupants]]
        name = "guest"
        met = [1.1, 1.3, 1.5]
        clothing = 0.7
        band = 0.5
        clothing_spread = 0.2
        """,
    )
    guest = OccupantSpec("guest", met=(1.1, 1.3, 1.5), clothing=0.7, band=0.5, clothing_spread=0.2)
    expected = SimulationConfig(
        home=HomeConfig(grid=GridConfig(reset_temperature=20.0), max_steps=150, shs_applied=False),
        occupants=(guest,),
        training=TrainingConfig(episodes=50, disturbance_rate=0.1, felt_comfort_start=False),
    )
    assert load_config(path) == expected


def test_load_config_accepts_paper_letters(tmp_path):
    config = load_config(write(tmp_path, 'occupants = ["c", "e"]\n'))
    assert config.occupants == (OccupantSpec.paper("c"), OccupantSpec.paper("e"))
    assert config.home == HomeConfig() and config.training == TrainingConfig()


def test_to_dict_from_dict_round_trip():
    config = SimulationConfig(
        occupants=(OccupantSpec("guest", met=(1.1, 1.3, 1.5)), OccupantSpec.paper("d")),
        training=TrainingConfig(episodes=77),
    )
    assert SimulationConfig.from_dict(config.to_dict()) == config


@pytest.mark.parametrize(
    ("text", "parts"),
    [
        ("[home]\ncolour = 'red'\n", ("home: unknown key(s) ['colour']", "max_steps")),
        ("[home.grid]\nsize = 3\n", ("home.grid: unknown key(s) ['size']", "reset_temperature")),
        ("[training]\nepochs = 3\n", ("training: unknown key(s) ['epochs']", "episodes")),
        (
            "[[occupants]]\nname = 'x'\nmet = [1, 1, 1]\nage = 30\n",
            ("occupants: unknown key(s) ['age']", "band"),
        ),
        ("[shs]\nalpha = 0.1\n", ("config: unknown section(s) ['shs']",)),
        ("occupants = ['z']\n", ("unknown occupant 'z'",)),
        ("[training]\nepisodes = 0\n", ("training.episodes = 0",)),
        ("[[occupants]]\nname = 'x'\nmet = [1.0, 1.2]\n", ("'x'.met", "exactly 3")),
    ],
)
def test_load_config_rejects_bad_files_by_name(tmp_path, text, parts):
    with raises_naming(*parts):
        load_config(write(tmp_path, text))


# Issue 12 case 7: TOML values of the wrong type or shape are errors naming the field, not
# TypeErrors; case 8: PMV inputs outside ISO 7730's ranges are refused (the model is not defined).
@pytest.mark.parametrize(
    ("text", "parts"),
    [
        ("[[occupants]]\nname = 'x'\nmet = [1, 1, 1]\nband = '0.5'\n", ("band = '0.5'", "number")),
        ("[[occupants]]\nname = 'x'\nmet = [1, 1, 1]\nband = 7\n", ("'x'.band = 7", "≤ 3")),
        ("[[occupants]]\nname = 'x'\nmet = [1, 1, 1]\nclothing = 'x'\n", ("clothing = 'x'",)),
        ("[[occupants]]\nname = 'x'\nmet = '1.2'\n", ("met = '1.2'", "a list of 3")),
        ("[[occupants]]\nname = 'x'\nmet = [1, 'a', 1]\n", ("met = [1, 'a', 1]", "numbers")),
        ("[[occupants]]\nmet = [1, 1, 1]\n", ("occupants: missing key(s) ['name']",)),
        ("[[occupants]]\nname = 3\nmet = [1, 1, 1]\n", ("name = 3", "non-empty string")),
        ("occupants = 5\n", ("occupants = 5", "a list")),
        ("occupants = [5]\n", ("occupants = 5", "a table")),
        ("home = 5\n", ("home = 5", "[home] table")),
        ("[training]\nlearning_rate = 'x'\n", ("training.learning_rate = 'x'", "number, not str")),
        ("[training]\nepisodes = true\n", ("training.episodes = True", "whole number")),
        ("[training]\nlearning_rate = nan\n", ("training.learning_rate = nan", "finite")),
        ("[home]\nshs_applied = 1\n", ("home.shs_applied = 1", "true or false")),
        ("[home]\nmean_radiant_temperature = '25'\n", ("mean_radiant_temperature = '25'",)),
        ("[home.grid]\ntemperature_step = 'x'\n", ("grid.temperature_step = 'x'",)),
        ("this is not toml", ("not a valid TOML file",)),
    ],
)
def test_load_config_rejects_wrong_types_by_name(tmp_path, text, parts):
    with raises_naming(*parts):
        load_config(write(tmp_path, text))


def test_load_config_of_a_folder_is_a_value_error(tmp_path):
    with raises_naming(str(tmp_path), "folder"):
        load_config(tmp_path)


@pytest.mark.parametrize(
    ("build", "parts"),
    [
        (lambda: OccupantSpec("x", met=(0.1, 1, 1)), ("met = (0.1, 1, 1)", "0.8–4 met", "ISO")),
        (lambda: OccupantSpec("x", met=(1, 1, 10)), ("met = (1, 1, 10)", "0.8–4 met")),
        (lambda: OccupantSpec("x", met=(1, 1, 1), clothing=10.0), ("clothing = 10.0", "0–2 clo")),
        (
            lambda: OccupantSpec("x", met=(1, 1, 1), band=7.0),
            ("band = 7.0", "≤ 3", "±3"),
        ),
        (lambda: HomeConfig(mean_radiant_temperature=500.0), ("temperature = 500.0", "10–40 °C")),
        (lambda: HomeConfig(air_speed=2.0), ("home.air_speed = 2.0", "0–1 m/s")),
        (lambda: HomeConfig(external_work=-1.0), ("home.external_work = -1.0",)),
    ],
)
def test_pmv_inputs_outside_iso_7730_are_refused(build, parts):
    with raises_naming(*parts):
        build()


def test_iso_7730_bounds_are_accepted():
    OccupantSpec("x", met=(0.8, 1, 4), clothing=2.0, band=3.0)
    HomeConfig(mean_radiant_temperature=10.0, air_speed=1.0)
    HomeConfig(mean_radiant_temperature=40.0)


# -- day-to-day clothing and the paper's occupant model ---------------------------------------


@pytest.mark.parametrize(
    ("clothing", "spread", "levels"),
    [
        (0.5, 0.1, (0.4, 0.5, 0.6)),  # the default: clo 0.5 ± 0.1 (SPEC §2, issue 10)
        (0.5, 0.0, (0.5,)),  # the paper's one outfit
        (1.0, 0.3, (0.7, 1.0, 1.3)),
        (0.05, 0.1, (0.0, 0.05, 0.15)),  # clipped to ISO 7730's 0 clo …
        (1.95, 0.2, (1.75, 1.95, 2.0)),  # … and 2 clo
        (0.0, 1.0, (0.0, 0.0, 1.0)),
    ],
)
def test_clothing_levels(clothing, spread, levels):
    spec = OccupantSpec("x", met=(1, 1, 1), clothing=clothing, clothing_spread=spread)
    assert spec.clothing_levels == pytest.approx(levels)


def test_paper_occupants_vary_their_clothing_by_default():
    assert OccupantSpec.paper("a").clothing_spread == 0.1
    assert OccupantSpec.paper("a", clothing_spread=0.0).clothing_levels == (0.5,)
    assert OccupantSpec.paper("c", band=0.5, clothing_spread=0.2).clothing_levels == pytest.approx(
        (0.3, 0.5, 0.7)
    )


@pytest.mark.parametrize(
    ("spread", "allowed"),
    [(-0.1, "0 … 1 clo"), (1.5, "0 … 1 clo"), (float("nan"), "finite"), ("0.1", "a number")],
)
def test_a_bad_clothing_spread_names_the_field(spread, allowed):
    with raises_naming(f"occupant 'x'.clothing_spread = {spread!r}", allowed):
        OccupantSpec("x", met=(1, 1, 1), clothing_spread=spread)


def test_a_bad_clothing_spread_in_toml_names_the_field(tmp_path):
    text = "[[occupants]]\nname = 'x'\nmet = [1, 1, 1]\nclothing_spread = 2.0\n"
    with raises_naming("'x'.clothing_spread = 2.0", "0 … 1 clo"):
        load_config(write(tmp_path, text))


def test_simulation_clothing_levels_are_three_if_any_occupant_varies():
    one = OccupantSpec.paper("a", clothing_spread=0.0)
    assert SimulationConfig(occupants=(one,)).clothing_levels == 1
    assert SimulationConfig(occupants=(one, OccupantSpec.paper("b"))).clothing_levels == 3
    assert SimulationConfig().clothing_levels == 3


def test_training_defaults_are_the_revised_occupant_model():
    training = TrainingConfig()
    assert training.felt_comfort_start and training.random_start
    assert training.disturbance_rate == 0.05


def test_paper_occupant_model_sets_the_papers_occupants_and_nothing_else():
    config = SimulationConfig(
        home=HomeConfig(max_steps=100),
        occupants=(
            OccupantSpec.paper("a"),
            OccupantSpec("guest", met=(1.1, 1.3, 1.5), clothing=0.7, band=0.5, clothing_spread=0.3),
        ),
        training=TrainingConfig(episodes=77, learning_rate=0.2, disturbance_rate=0.2),
    )
    paper = paper_occupant_model(config)
    assert PAPER_OCCUPANT_TRAINING == {
        "random_start": False,
        "disturbance_rate": 0.0,
        "felt_comfort_start": False,
    }
    # One outfit, reset-only training from the optimistic start (SPEC §3) …
    assert [spec.clothing_spread for spec in paper.occupants] == [0.0, 0.0]
    assert paper.clothing_levels == 1
    training = paper.training
    assert not training.random_start and not training.felt_comfort_start
    assert training.disturbance_rate == 0.0 and training.optimistic_start
    # … and every other setting as it was.
    assert paper.home == config.home
    assert training == dataclasses.replace(config.training, **PAPER_OCCUPANT_TRAINING)
    for before, after in zip(config.occupants, paper.occupants, strict=True):
        assert after == dataclasses.replace(before, clothing_spread=0.0)
    assert paper_occupant_model(paper) == paper
