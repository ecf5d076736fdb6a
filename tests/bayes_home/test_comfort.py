"""Tests of bayes_home.comfort against ISO 7730 Annex D, pythermalcomfort and closed forms."""

import csv
import re
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bayes_home.comfort import ISO_7730_LIMITS, comfort_penalty, pmv_grid, pmv_ppd

ANNEX_D_TABLE = Path(__file__).resolve().parent.parent / "data" / "iso7730_annex_d.csv"

# SPEC section 1 and 2: the home's grid and fixed comfort inputs.
HOME_TEMPERATURES = np.arange(15.0, 30.0)
HOME_HUMIDITIES = np.arange(30.0, 71.0, 5.0)
HOME_CLO, HOME_TR, HOME_VR = 0.5, 25.0, 0.0
# SPEC section 3: met of activities 0, 1, 2 for occupants H_a ... H_e.
OCCUPANT_MET = {
    "H_a": (1.00, 1.20, 1.40),
    "H_b": (1.15, 1.25, 1.45),
    "H_c": (1.15, 1.22, 1.35),
    "H_d": (1.15, 1.25, 1.40),
    "H_e": (1.05, 1.30, 1.45),
}

# SPEC section 2: PMV must match both references to 0.01.
PMV_TOLERANCE = 0.01

IN_RANGE = dict(tdb=25.0, tr=25.0, vr=0.1, rh=50.0, met=1.2, clo=0.5)


@pytest.fixture(scope="module")
def reference_pmv():
    """pythermalcomfort's ISO PMV, unrounded and unmasked (its first import compiles with numba)."""
    from pythermalcomfort.models import pmv_ppd_iso

    def pmv(tdb, tr, vr, rh, met, clo):
        result = pmv_ppd_iso(
            tdb, tr, vr, rh, met, clo, wme=0.0, limit_inputs=False, round_output=False
        )
        return np.asarray(result.pmv, dtype=float)

    return pmv


@pytest.fixture(scope="module")
def home_grid() -> tuple[np.ndarray, np.ndarray]:
    """Every distinct met of the SPEC occupants and the PMV over the home's grid for each."""
    mets = np.unique(np.concatenate([np.asarray(m) for m in OCCUPANT_MET.values()]))
    grid = pmv_grid(HOME_TEMPERATURES, HOME_HUMIDITIES, mets, HOME_CLO, HOME_TR, HOME_VR)
    return mets, np.asarray(grid)


def _annex_d_rows() -> dict[str, np.ndarray]:
    with ANNEX_D_TABLE.open() as handle:
        rows = list(csv.DictReader(line for line in handle if not line.startswith("#")))
    return {column: np.array([float(row[column]) for row in rows]) for column in rows[0]}


def test_annex_d_table():
    table = _annex_d_rows()
    inputs = {name: table[name] for name in ("tdb", "tr", "vr", "rh", "met", "clo")}
    result = pmv_ppd(**inputs)
    assert bool(jnp.all(result.within_limits))
    np.testing.assert_allclose(result.pmv, table["pmv"], rtol=0, atol=PMV_TOLERANCE)
    # PPD is tabulated to the nearest % (up to 0.5 off), from a PMV that may differ from ours by
    # ~0.005 (the table's own rounding); at the table's slope (< 50 %/PMV) that adds up to 0.25.
    np.testing.assert_allclose(result.ppd, table["ppd"], rtol=0, atol=0.75)


def test_ppd_closed_form_at_neutral():
    # ISO 7730 eq. (5): PPD = 100 - 95 exp(0) = 5 % at PMV = 0, and PPD >= 5 % elsewhere.
    temperatures = jnp.linspace(10.0, 30.0, 201)
    result = pmv_ppd(temperatures, 25.0, 0.1, 50.0, 1.2, 0.5)
    pmv, ppd = np.asarray(result.pmv), np.asarray(result.ppd)
    expected = 100.0 - 95.0 * np.exp(-0.03353 * pmv**4 - 0.2179 * pmv**2)
    np.testing.assert_allclose(ppd, expected, rtol=1e-5)  # float32 against float64 arithmetic.
    assert ppd.min() >= 5.0 - 1e-4  # float32 rounding of 100 - 95.


def test_random_points_match_pythermalcomfort(reference_pmv):
    rng = np.random.default_rng(7730)
    n = 400
    inputs = {
        "tdb": rng.uniform(10.0, 30.0, n),
        "tr": rng.uniform(10.0, 40.0, n),
        "vr": rng.uniform(0.0, 1.0, n),
        "met": rng.uniform(0.8, 4.0, n),
        "clo": rng.uniform(0.0, 2.0, n),
    }
    # Draw rh so that the vapour pressure stays inside ISO 7730's 0-2700 Pa.
    saturation_pa_per_percent = 10.0 * np.exp(16.6536 - 4030.183 / (inputs["tdb"] + 235.0))
    inputs["rh"] = rng.uniform(0.0, np.minimum(100.0, 2700.0 / saturation_pa_per_percent))
    result = pmv_ppd(**inputs)
    assert bool(jnp.all(result.within_limits))
    np.testing.assert_allclose(result.pmv, reference_pmv(**inputs), rtol=0, atol=PMV_TOLERANCE)


def test_home_grid_matches_pythermalcomfort(reference_pmv, home_grid):
    mets, grid = home_grid
    expected = reference_pmv(
        HOME_TEMPERATURES[None, :, None],
        HOME_TR,
        HOME_VR,
        HOME_HUMIDITIES[None, None, :],
        mets[:, None, None],
        HOME_CLO,
    )
    assert grid.shape == (len(mets), len(HOME_TEMPERATURES), len(HOME_HUMIDITIES))
    np.testing.assert_allclose(grid, expected, rtol=0, atol=PMV_TOLERANCE)


def test_home_grid_is_computable_beyond_pmv_2(home_grid):
    mets, grid = home_grid
    assert np.all(np.isfinite(grid))
    # At 15 °C a resting occupant (met 1.0) is colder than PMV -2, which ISO 7730 would reject.
    assert grid[mets == 1.0, HOME_TEMPERATURES == 15.0].max() < -2.0
    # 29 °C at 70 %RH is outside ISO 7730's vapour pressure range, yet computed and flagged.
    result = pmv_ppd(29.0, HOME_TR, HOME_VR, 70.0, 1.0, HOME_CLO, limit_inputs=False)
    assert np.isfinite(float(result.pmv))
    assert not bool(result.within_limits)


@pytest.mark.parametrize(
    ("changed", "message"),
    [
        ({"tdb": 35.0}, "tdb = 35.0 °C is outside ISO 7730's range 10–30 °C"),
        ({"tdb": [20.0, 9.5]}, "tdb = 9.5 °C is outside ISO 7730's range 10–30 °C"),
        ({"tr": 41.0}, "tr = 41.0 °C is outside ISO 7730's range 10–40 °C"),
        ({"vr": 1.2}, "vr = 1.2 m/s is outside ISO 7730's range 0–1 m/s"),
        ({"vr": -0.1}, "vr = -0.1 m/s is outside ISO 7730's range 0–1 m/s"),
        ({"rh": 101.0}, "rh = 101.0 % is outside the physical range 0–100 %"),
        ({"met": 0.7}, "met = 0.7 met is outside ISO 7730's range 0.8–4 met"),
        ({"met": 4.1}, "met = 4.1 met is outside ISO 7730's range 0.8–4 met"),
        ({"clo": 2.5}, "clo = 2.5 clo is outside ISO 7730's range 0–2 clo"),
        (
            {"tdb": 29.0, "rh": 70.0},
            "rh = 70.0 % at tdb = 29.0 °C gives a water vapour pressure of 2804 Pa, "
            "outside ISO 7730's range 0–2700 Pa",
        ),
    ],
)
def test_out_of_range_input_raises(changed, message):
    inputs = IN_RANGE | changed
    with pytest.raises(ValueError, match=re.escape(message + " (pass limit_inputs=False")):
        pmv_ppd(**inputs)
    result = pmv_ppd(**inputs, limit_inputs=False)
    assert not bool(jnp.all(result.within_limits))


def test_limits_are_inclusive_and_match_pythermalcomfort():
    # pythermalcomfort 4.8 keeps the end points of each range; so do we.
    expected = {"tdb": (10, 30), "tr": (10, 40), "vr": (0, 1), "met": (0.8, 4), "clo": (0, 2)}
    for name, (low, high) in expected.items():
        assert ISO_7730_LIMITS[name][:2] == (low, high)
        for edge in (low, high):
            assert bool(pmv_ppd(**(IN_RANGE | {name: edge})).within_limits)


def test_traced_out_of_range_gives_nan_and_flag():
    temperatures = jnp.array([25.0, 35.0, 5.0])
    jitted = jax.jit(pmv_ppd, static_argnames="limit_inputs")
    limited = jitted(temperatures, 25.0, 0.1, 50.0, 1.2, 0.5)
    np.testing.assert_array_equal(limited.within_limits, [True, False, False])
    assert np.isfinite(limited.pmv[0]) and np.isfinite(limited.ppd[0])
    assert np.all(np.isnan(limited.pmv[1:])) and np.all(np.isnan(limited.ppd[1:]))
    unlimited = jitted(temperatures, 25.0, 0.1, 50.0, 1.2, 0.5, limit_inputs=False)
    np.testing.assert_array_equal(unlimited.within_limits, [True, False, False])
    assert np.all(np.isfinite(unlimited.pmv))


def test_limit_inputs_must_be_a_bool():
    with pytest.raises(TypeError, match="limit_inputs = 1 must be a Python bool"):
        pmv_ppd(**IN_RANGE, limit_inputs=1)


def test_jit_matches_eager_and_broadcasts(rng):
    tdb = rng.uniform(15.0, 29.0, size=(3, 1))
    rh = rng.uniform(30.0, 70.0, size=(4,))
    met = rng.uniform(1.0, 1.5, size=(2, 1, 1))
    eager = pmv_ppd(tdb, 25.0, 0.1, rh, met, 0.5)
    jitted = jax.jit(pmv_ppd)(tdb, 25.0, 0.1, rh, met, 0.5)
    for field in (eager.pmv, eager.ppd, eager.within_limits, jitted.pmv):
        assert field.shape == (2, 3, 4)
    # The same XLA program either way, up to float32 reassociation by the compiler.
    np.testing.assert_allclose(jitted.pmv, eager.pmv, rtol=0, atol=1e-5)
    np.testing.assert_allclose(jitted.ppd, eager.ppd, rtol=1e-5)
    np.testing.assert_array_equal(jitted.within_limits, eager.within_limits)
    # Broadcasting equals computing each point on its own.
    single = pmv_ppd(float(tdb[2, 0]), 25.0, 0.1, float(rh[1]), float(met[1, 0, 0]), 0.5)
    np.testing.assert_allclose(eager.pmv[1, 2, 1], single.pmv, rtol=0, atol=1e-5)


def test_vmap_matches_batched_call(rng):
    tdb = jnp.asarray(rng.uniform(15.0, 29.0, size=6))
    met = jnp.asarray(rng.uniform(1.0, 1.5, size=6))
    mapped = jax.vmap(lambda t, m: pmv_ppd(t, 25.0, 0.0, 50.0, m, 0.5, limit_inputs=False))(
        tdb, met
    )
    batched = pmv_ppd(tdb, 25.0, 0.0, 50.0, met, 0.5, limit_inputs=False)
    # vmap runs the surface solve until all points converge; batched does the same.
    np.testing.assert_allclose(mapped.pmv, batched.pmv, rtol=0, atol=1e-5)
    np.testing.assert_array_equal(mapped.within_limits, batched.within_limits)


@pytest.mark.parametrize("band", [0.25, 0.50])
def test_comfort_penalty_boundaries(band):
    step = 1e-3  # Far above float32 resolution near 1.5 (1e-7), far below the tiers' spacing.
    boundaries = [band, 1.0, 1.5]
    pmv = np.array([0.0] + [b + offset for b in boundaries for offset in (-step, 0.0, step)])
    expected = np.array([0, 0, 0, -1, -1, -1, -2, -2, -2, -3], dtype=float)
    np.testing.assert_array_equal(comfort_penalty(pmv, band), expected)
    np.testing.assert_array_equal(comfort_penalty(-pmv, band), expected)  # Symmetric in PMV.
    np.testing.assert_array_equal(jax.jit(comfort_penalty)(pmv, band), expected)


def test_comfort_penalty_broadcasts_bands_and_keeps_nan():
    penalty = comfort_penalty(jnp.array([[0.4], [np.nan]]), jnp.array([0.25, 0.5]))
    np.testing.assert_array_equal(penalty, [[-1.0, 0.0], [np.nan, np.nan]])


@pytest.mark.parametrize("band", [0.0, -0.25, np.nan])
def test_comfort_penalty_rejects_bad_band(band):
    with pytest.raises(ValueError, match=re.escape(f"band = {float(band)!r} must be a positive")):
        comfort_penalty(0.1, band)


def test_pmv_grid_equals_pointwise_pmv(home_grid):
    mets, grid = home_grid
    met_mesh, temperature_mesh, humidity_mesh = np.meshgrid(
        mets, HOME_TEMPERATURES, HOME_HUMIDITIES, indexing="ij"
    )
    pointwise = pmv_ppd(
        temperature_mesh.ravel(),
        HOME_TR,
        HOME_VR,
        humidity_mesh.ravel(),
        met_mesh.ravel(),
        HOME_CLO,
        limit_inputs=False,
    ).pmv
    # Same function, different array layout: only float32 reassociation may differ.
    np.testing.assert_allclose(grid.ravel(), pointwise, rtol=0, atol=1e-5)


def test_comfortable_temperature_falls_with_met(home_grid):
    mets, grid = home_grid
    at_50 = grid[:, :, list(HOME_HUMIDITIES).index(50.0)]
    comfortable = {
        met: HOME_TEMPERATURES[np.abs(at_50[list(mets).index(met)]) <= 0.25]
        for met in (1.0, 1.2, 1.4)
    }
    # SPEC section 3 with d = 0.25 at H = 50: about 26-27, 23-25 and 21-23 °C.
    assert set(comfortable[1.0]) <= {26.0, 27.0} and len(comfortable[1.0]) > 0
    assert set(comfortable[1.2]) <= {23.0, 24.0, 25.0} and len(comfortable[1.2]) > 0
    assert set(comfortable[1.4]) <= {21.0, 22.0, 23.0} and len(comfortable[1.4]) > 0
    # The ranges may share an end point (as SPEC's do), but the most neutral temperature falls.
    assert comfortable[1.0].min() >= comfortable[1.2].max()
    assert comfortable[1.2].min() >= comfortable[1.4].max()
    neutral = [
        HOME_TEMPERATURES[np.argmin(np.abs(at_50[list(mets).index(m)]))] for m in comfortable
    ]
    assert neutral[0] > neutral[1] > neutral[2]
    # PMV rises with temperature and met at every humidity.
    assert np.all(np.diff(grid, axis=1) > 0) and np.all(np.diff(grid, axis=0) > 0)


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        ({"vr": -1.0}, "PMV is not finite at met = 1.0, temperature = 15.0 °C, humidity = 30.0 %"),
        ({"met": [[1.0]]}, "met has shape (1, 1); a non-empty 1-D array is required"),
        ({"temperatures": []}, "temperatures has shape (0,); a non-empty 1-D array is required"),
        ({"clo": [0.5, 1.0]}, "clo has shape (2,); a scalar is required"),
    ],
)
def test_pmv_grid_errors(arguments, message):
    inputs = dict(
        temperatures=HOME_TEMPERATURES,
        humidities=HOME_HUMIDITIES,
        met=[1.0, 1.2],
        clo=HOME_CLO,
        tr=HOME_TR,
        vr=HOME_VR,
    )
    with pytest.raises(ValueError, match=re.escape(message)):
        pmv_grid(**(inputs | arguments))
