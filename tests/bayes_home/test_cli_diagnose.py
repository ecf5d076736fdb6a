"""``bayes-home diagnose`` on a log drawn from the model: its files, its output, its errors.

The log has the shape of ``tests/inference/test_diagnostics.py``'s data (20 episodes of 120 valid
steps) and the command runs with its defaults, so both share the compiled samplers.
"""

import jax
import numpy as np
import pandas as pd
import pytest
import xarray as xr

from bayes_home.cli import main
from bayes_home.cli.diagnose import OUTPUT_FILES, write_outputs
from bayes_home.steplog import write_step_log
from inference.diagnostics import IDENTITY_VARIABLE, DiagnosticsResult
from models import episode_batch
from tests.bayes_home.test_cli_identify import TRUE_MEAN, TRUE_STD, model_log_columns

LABELS = [0, 1] * 10  # two occupants x 10 episodes


# Leaving out a whole episode moves the posterior a lot: PSIS warns (k > 0.7); loo.csv says so.
pytestmark = pytest.mark.filterwarnings("ignore:Estimated shape parameter of Pareto")


@pytest.fixture(scope="module")
def diagnosed(tmp_path_factory):
    """The log and the output folder of one ``diagnose`` run with default settings."""
    folder = tmp_path_factory.mktemp("diagnose")
    write_step_log(
        folder / "log.csv", model_log_columns(5, TRUE_MEAN, TRUE_STD, LABELS, ("a", "b"), 40)
    )
    code = main(
        ["diagnose", str(folder / "log.csv"), "--out", str(folder / "out"), "--no-progress"]
    )
    return folder, code


def test_diagnose_writes_all_six_files(diagnosed):
    folder, code = diagnosed
    assert code == 0
    out = folder / "out"
    assert sorted(path.name for path in out.iterdir()) == sorted(OUTPUT_FILES)  # no temporaries
    for name in OUTPUT_FILES:
        assert (out / name).stat().st_size > 0
    for name in ("trace.png", "posterior.png", "ppc.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_summary_reports_converged_preferences(diagnosed):
    folder, _ = diagnosed
    summary = pd.read_csv(folder / "out" / "summary.csv", index_col="parameter")
    for column in ("mean", "sd", "hdi94_lb", "hdi94_ub", "ess_bulk", "ess_tail", "r_hat"):
        assert column in summary.columns
    assert len(summary) == 24  # 2 occupants x 3 activities x (T, H) x (mean, sd)
    assert summary["r_hat"].max() <= 1.01
    # Occupants are ordered by activity-0 temperature: b (24.5 degC) first, then a (26 degC).
    np.testing.assert_allclose(
        summary.loc[["temperature_mean[0, 0]", "temperature_mean[1, 0]"], "mean"],
        [24.5, 26.0],
        atol=0.2,  # ~3 posterior sds of a mean from ~400 readings with sigma 0.7
    )


def test_posterior_file_holds_the_identity_posterior(diagnosed):
    folder, _ = diagnosed
    tree = xr.open_datatree(folder / "out" / "posterior.nc", engine="h5netcdf")
    identity = tree["posterior"][IDENTITY_VARIABLE]
    assert identity.dims == ("chain", "draw", "episode", "occupant")
    best = identity.mean(("chain", "draw")).values.argmax(1)
    np.testing.assert_array_equal(best, 1 - np.array(LABELS))  # a is occupant 1, b occupant 0
    assert set(tree["log_likelihood"].data_vars) == {"episode_log_likelihood"}
    assert tree["observed_data"]["temperature"].shape == (20, 120)


def test_loo_table_compares_both_representations(diagnosed):
    folder, _ = diagnosed
    loo = pd.read_csv(folder / "out" / "loo.csv", index_col="model")
    assert list(loo.index) == ["12d", "4d"]  # activity-specific data: 12d ranks first
    assert {"elpd", "elpd_diff", "dse", "weight"} <= set(loo.columns)


def test_a_failed_write_leaves_no_file(diagnosed, tmp_path):
    folder, _ = diagnosed

    class BrokenTable:
        def to_csv(self, *args, **kwargs):
            raise OSError("disk full")

    tree = xr.open_datatree(folder / "out" / "posterior.nc", engine="h5netcdf")
    summary = pd.read_csv(folder / "out" / "summary.csv", index_col="parameter")
    result = DiagnosticsResult(
        posterior=tree, posterior_4d=tree, summary=summary, loo=BrokenTable()
    )
    activity = np.repeat(np.arange(3), 40)[None].repeat(20, 0)
    observed = tree["observed_data"]
    episodes = episode_batch(activity, observed["temperature"].values, observed["humidity"].values)
    with pytest.raises(OSError, match="disk full"):
        write_outputs(result, jax.random.key(0), episodes, tmp_path / "out")
    assert list((tmp_path / "out").iterdir()) == []


def test_occupants_are_required_without_labels(capsys, tmp_path):
    log = tmp_path / "log.csv"
    log.write_text("episode,activity,temperature,humidity\n0,0,26,50\n1,0,24,50\n")
    code = main(["diagnose", str(log), "--out", str(tmp_path / "out")])
    assert code == 2
    assert "--occupants: required" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_empty_episode_is_an_error_before_anything_is_written(capsys, tmp_path):
    log = tmp_path / "log.csv"
    log.write_text("episode,activity,temperature,humidity\n0,0,26,50\n1,0,,50\n")
    code = main(["diagnose", str(log), "--out", str(tmp_path / "out"), "--occupants", "2"])
    assert code == 2
    assert "episode 1: no usable observation" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_diagnose_help_lists_the_outputs(capsys):
    with pytest.raises(SystemExit):
        main(["diagnose", "--help"])
    text = capsys.readouterr().out
    for name in OUTPUT_FILES:
        assert name in text
