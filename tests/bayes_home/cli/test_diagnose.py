"""``bayes-home diagnose`` on a log drawn from the model: its files, its output, its errors.

Plumbing only: the command runs with tiny chains (2 chains of 25 draws after 10 warm-up draws,
the fewest PSIS-LOO accepts comfortably; trees at most 5 deep, as the short warm-up leaves a
small step), so the files' layout and the options' effect are checked, not the statistics.
Recovery, convergence, the identity posterior and the LOO ranking at the defaults (2 x 500
draws) are tested on data of the same shape (20 episodes of 120 valid steps) in
``tests/inference/test_diagnostics.py``.
"""

import contextlib
import io
import os
import stat

import jax
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest
import xarray as xr

from bayes_home.cli import main
from bayes_home.cli.diagnose import OUTPUT_FILES, write_outputs
from bayes_home.steplog import write_step_log
from inference import diagnostic_plots, diagnostics
from inference.diagnostics import IDENTITY_VARIABLE, DiagnosticsResult, NutsConfig
from models import episode_batch
from tests.bayes_home.cli.model_logs import TRUE_MEAN, TRUE_STD, model_log_columns

LABELS = [0, 1] * 10  # two occupants x 10 episodes
CHAINS, DRAWS = 2, 25
SHORT = ["--draws", str(DRAWS), "--warmup", "10", "--max-tree-depth", "5", "--no-progress"]
TINY = ["--chains", str(CHAINS), *SHORT]


# Leaving out a whole episode moves the posterior a lot: PSIS warns (k > 0.7); loo.csv says so.
pytestmark = pytest.mark.filterwarnings("ignore:Estimated shape parameter of Pareto")


@pytest.fixture(scope="module")
def diagnosed(tmp_path_factory):
    """The log folder, exit code and printed text of one tiny ``diagnose`` run."""
    folder = tmp_path_factory.mktemp("diagnose")
    write_step_log(
        folder / "log.csv", model_log_columns(5, TRUE_MEAN, TRUE_STD, LABELS, ("a", "b"), 40)
    )
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        code = main(["diagnose", str(folder / "log.csv"), "--out", str(folder / "out"), *TINY])
    return folder, code, printed.getvalue()


def test_diagnose_writes_all_six_files(diagnosed):
    folder, code, printed = diagnosed
    assert code == 0
    out = folder / "out"
    assert sorted(path.name for path in out.iterdir()) == sorted(OUTPUT_FILES)  # no temporaries
    for name in OUTPUT_FILES:
        assert (out / name).stat().st_size > 0
    for name in ("trace.png", "posterior.png", "ppc.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"wrote {out / 'posterior.nc'}" in printed


def test_summary_has_every_preference_and_the_printed_verdict(diagnosed):
    folder, _, printed = diagnosed
    summary = pd.read_csv(folder / "out" / "summary.csv", index_col="parameter")
    for column in ("mean", "sd", "hdi94_lb", "hdi94_ub", "ess_bulk", "ess_tail", "r_hat"):
        assert column in summary.columns
    assert len(summary) == 24  # 2 occupants x 3 activities x (T, H) x (mean, sd)
    assert {"temperature_mean[0, 0]", "humidity_std[1, 2]"} <= set(summary.index)
    assert f"max r_hat {summary['r_hat'].max():.4f}: " in printed


def test_posterior_file_holds_the_identity_posterior(diagnosed):
    folder, _, _ = diagnosed
    tree = xr.open_datatree(folder / "out" / "posterior.nc", engine="h5netcdf")
    identity = tree["posterior"][IDENTITY_VARIABLE]
    assert identity.dims == ("chain", "draw", "episode", "occupant")
    assert identity.shape == (CHAINS, DRAWS, len(LABELS), 2)  # --chains and --draws honoured
    np.testing.assert_allclose(identity.sum("occupant"), 1.0, rtol=1e-5)  # float32 sums
    assert set(tree["log_likelihood"].data_vars) == {"episode_log_likelihood"}
    assert tree["observed_data"]["temperature"].shape == (20, 120)


def test_loo_table_compares_both_representations(diagnosed):
    folder, _, _ = diagnosed
    loo = pd.read_csv(folder / "out" / "loo.csv", index_col="model")
    assert sorted(loo.index) == ["12d", "4d"]  # the ranking is tested in tests/inference
    assert {"elpd", "elpd_diff", "dse", "weight"} <= set(loo.columns)


def _stored_result(folder, loo=None):
    """The fixture run's outputs as a DiagnosticsResult (``loo`` replaced if given) and its
    episodes, for ``write_outputs``."""
    tree = xr.open_datatree(folder / "out" / "posterior.nc", engine="h5netcdf")
    summary = pd.read_csv(folder / "out" / "summary.csv", index_col="parameter")
    if loo is None:
        loo = pd.read_csv(folder / "out" / "loo.csv", index_col="model")
    result = DiagnosticsResult(posterior=tree, posterior_4d=tree, summary=summary, loo=loo)
    activity = np.repeat(np.arange(3), 40)[None].repeat(20, 0)
    observed = tree["observed_data"]
    episodes = episode_batch(activity, observed["temperature"].values, observed["humidity"].values)
    return result, episodes


@pytest.fixture
def no_plots(monkeypatch):
    for name in ("plot_trace", "plot_posterior", "plot_ppc"):  # rendering is tested above
        monkeypatch.setattr(diagnostic_plots, name, lambda *args, **kwargs: plt.figure())


def test_a_single_chain_runs(diagnosed, tmp_path, no_plots):
    folder, _, _ = diagnosed
    options = ["--chains", "1", *SHORT]
    with contextlib.redirect_stdout(io.StringIO()):
        code = main(["diagnose", str(folder / "log.csv"), "--out", str(tmp_path), *options])
    assert code == 0
    tree = xr.open_datatree(tmp_path / "posterior.nc", engine="h5netcdf")
    assert tree["posterior"][IDENTITY_VARIABLE].shape == (1, DRAWS, len(LABELS), 2)


def test_a_failed_write_leaves_no_file(diagnosed, tmp_path, no_plots):
    class BrokenTable:
        def to_csv(self, *args, **kwargs):
            raise OSError("disk full")

    result, episodes = _stored_result(diagnosed[0], loo=BrokenTable())
    with pytest.raises(OSError, match="disk full"):
        write_outputs(result, jax.random.key(0), episodes, tmp_path / "out")
    assert list((tmp_path / "out").iterdir()) == []


def test_outputs_get_the_umask_keep_a_mode_and_follow_a_symlink(diagnosed, tmp_path, no_plots):
    out, elsewhere = tmp_path / "out", tmp_path / "elsewhere"
    out.mkdir()
    elsewhere.mkdir()
    (out / "summary.csv").write_text("old")
    (out / "summary.csv").chmod(0o640)
    (out / "loo.csv").symlink_to(elsewhere / "loo.csv")
    result, episodes = _stored_result(diagnosed[0])
    previous = os.umask(0o022)
    try:
        write_outputs(result, jax.random.key(0), episodes, out)
    finally:
        os.umask(previous)
    modes = {name: stat.S_IMODE(os.stat(out / name).st_mode) for name in OUTPUT_FILES}
    assert modes == {name: 0o640 if name == "summary.csv" else 0o644 for name in OUTPUT_FILES}
    assert (out / "loo.csv").is_symlink() and (elsewhere / "loo.csv").read_text().startswith(
        "model"
    )
    assert [p.name for p in elsewhere.iterdir()] == ["loo.csv"]  # no temporary left


@pytest.mark.parametrize("bad", ["file", "file/sub", "folder_named_summary"])
def test_an_unwritable_out_is_refused_before_the_fit(bad, diagnosed, tmp_path, capsys, monkeypatch):
    def no_fit(*args, **kwargs):
        raise AssertionError("the fit started")

    monkeypatch.setattr(diagnostics, "run_diagnostics", no_fit)
    (tmp_path / "file").write_text("x")
    (tmp_path / "folder_named_summary" / "summary.csv").mkdir(parents=True)
    out = tmp_path / bad
    code = main(["diagnose", str(diagnosed[0] / "log.csv"), "--out", str(out), *TINY])
    assert code == 2
    error = capsys.readouterr().err
    assert error.startswith(f"bayes-home diagnose: error: --out {out}: ")
    assert error.count("\n") == 1


class _Recorded(Exception):
    """Stops a command once the test has what it needs."""


def test_the_sampler_gets_the_tree_depth_asked_for(diagnosed, tmp_path, monkeypatch):
    asked = []

    def record(key, episodes, episode_ids, n_occupants, config, grid):
        asked.append(config.max_tree_depth)
        raise _Recorded

    monkeypatch.setattr(diagnostics, "run_diagnostics", record)
    log = str(diagnosed[0] / "log.csv")
    for options in (["--max-tree-depth", "3"], []):
        with pytest.raises(_Recorded):
            main(["diagnose", log, "--out", str(tmp_path / "out"), *options])
    assert asked == [3, NutsConfig().max_tree_depth]  # the library's default without it


def test_a_tree_depth_below_one_is_refused(diagnosed, capsys, tmp_path):
    log = str(diagnosed[0] / "log.csv")
    with pytest.raises(SystemExit) as stopped:
        main(["diagnose", log, "--out", str(tmp_path / "out"), "--max-tree-depth", "0"])
    assert stopped.value.code == 2
    assert "--max-tree-depth" in capsys.readouterr().err


def test_occupants_are_required_without_labels(capsys, tmp_path):
    log = tmp_path / "log.csv"
    log.write_text("episode,activity,temperature,humidity\n0,0,26,50\n1,0,24,50\n")
    code = main(["diagnose", str(log), "--out", str(tmp_path / "out")])
    assert code == 2
    assert "--occupant-count: required" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_empty_episode_is_an_error_before_anything_is_written(capsys, tmp_path):
    log = tmp_path / "log.csv"
    log.write_text("episode,activity,temperature,humidity\n0,0,26,50\n1,0,,50\n")
    code = main(["diagnose", str(log), "--out", str(tmp_path / "out"), "--occupant-count", "2"])
    assert code == 2
    assert "episode 1: no usable observation" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_diagnose_help_lists_the_outputs(capsys):
    with pytest.raises(SystemExit):
        main(["diagnose", "--help"])
    text = capsys.readouterr().out
    for name in OUTPUT_FILES:
        assert name in text


def test_readings_grid_on_a_continuous_log_is_refused_before_the_fit(diagnosed, capsys, tmp_path):
    """The fixture's log holds readings drawn from the continuous model: asking for the grid
    likelihood names the option and writes nothing (the check runs before NUTS)."""
    folder, _, _ = diagnosed
    out = tmp_path / "out"
    code = main(["diagnose", str(folder / "log.csv"), "--out", str(out), "--readings", "grid"])
    assert code == 2
    error = capsys.readouterr().err
    assert "--readings grid: the log has no run record naming its home's grid" in error
    assert not out.exists()


def test_the_printed_verdict_names_continuous_readings(diagnosed):
    _, _, printed = diagnosed
    assert "readings: continuous, Gaussian densities (no grid in the log)" in printed
