"""``bayes-home diagnose``: NUTS on a step log's episodes, ArviZ summaries, plots and LOO."""

import argparse
import os
from pathlib import Path

import jax

from bayes_home.cli.readings import add_readings_argument, describe_readings, readings_grid
from bayes_home.steplog import read_step_log, step_log_to_episodes
from inference.files import (
    check_output_folder,
    create_temporary,
    output_target,
    replace_with_temporary,
)
from inference.nuts_settings import CHAIN_METHODS, CI_PROB, NutsConfig

__all__ = ["OUTPUT_FILES", "add_parser", "run_diagnose", "write_outputs"]

OUTPUT_FILES = ("posterior.nc", "summary.csv", "trace.png", "posterior.png", "ppc.png", "loo.csv")

_EPILOG = f"""\
Writes into DIR (created if needed), all or nothing:
  posterior.nc   ArviZ DataTree (NetCDF): posterior of the 12d preferences, the posterior
                 probability of each episode's occupant ('identity_probability', by
                 enumeration per draw), sample stats, per-episode log-likelihood, observations
  summary.csv    mean, sd, {CI_PROB:.0%} HDI, ess_bulk, ess_tail, r_hat per parameter
  trace.png      traces and per-chain densities
  posterior.png  marginal posteriors with their HDI
  ppc.png        posterior predictive check: observed vs replicated T and H per activity
                 (readings on a grid: the share at each grid point against the replicates'
                 90% band; continuous readings: empirical CDFs)
  loo.csv        PSIS-LOO over episodes: 12d (per-activity) against 4d (one preference) model,
                 and on a grid also the 12d model of independent grid readings ("12d
                 independent") and the continuous Gaussian 12d model ("12d continuous")

Readings on a grid (the home's 1 °C and 5 %RH steps; --readings auto takes it from the log's
run record LOG.run.json written by simulate, else finds it in the log: every value a whole
number of steps apart, each repeated) are fitted with the daily-aims model and no sd floor:
each episode's activity has an aim drawn from the occupant's preference (its sd: the spread
between days), and the readings are grid cells around the aim (temperature_within_std,
humidity_within_std: the spread within a day, in summary.csv), so a day of equal readings
counts as one choice. Continuous readings keep independent Gaussian densities and their floor
(0.5 °C, 1 %RH).

The identities are unknown to the model (marginalised); occupants are ordered by their
activity-0 mean temperature, so occupant 0 is the one preferring the coolest activity 0.
The log is a step-log CSV; only episode, activity, temperature and humidity are needed.

Example:
  bayes-home diagnose log.csv --out diagnostics --chains 2 --draws 500 --warmup 500"""


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value}: must be an integer >= 1")
    return value


def write_outputs(result, key, episodes, out_dir: str | os.PathLike, ppc=None) -> list[Path]:
    """Render every output, then move them into ``out_dir`` together.

    Each file is first written to a temporary name beside its target; only when all six exist
    are they renamed (``replace_with_temporary``) to their final names. On an error the
    temporaries are removed and no output file is created or replaced. Modes and symlinks as
    ``atomic_write``: a new file gets ``0o666 & ~umask``, a replaced one keeps its mode, a
    symlink's target is replaced (its temporary staged in the target's folder). ``ppc``: the
    grid PPC's statistics (``grid_ppc``) to draw, if the readings lie on a grid.
    """
    import matplotlib.pyplot as plt

    from inference.diagnostic_plots import plot_grid_ppc, plot_posterior, plot_ppc, plot_trace

    out_dir = Path(out_dir)
    staged: dict[str, Path] = {}

    def stage(name: str) -> Path:
        staged[name] = create_temporary(output_target(out_dir / name))
        return staged[name]

    figures = {
        "trace.png": plot_trace(result.posterior),
        "posterior.png": plot_posterior(result.posterior),
        "ppc.png": plot_ppc(key, result.posterior, episodes) if ppc is None else plot_grid_ppc(ppc),
    }
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        result.posterior.to_netcdf(stage("posterior.nc"), engine="h5netcdf")
        result.summary.to_csv(stage("summary.csv"), index_label="parameter")
        result.loo.to_csv(stage("loo.csv"), index_label="model")
        for name, figure in figures.items():
            figure.savefig(stage(name), format="png", dpi=110)
        for name, temporary in staged.items():
            replace_with_temporary(temporary, output_target(out_dir / name))
    except BaseException:
        for temporary in staged.values():
            temporary.unlink(missing_ok=True)
        raise
    finally:
        for figure in figures.values():
            plt.close(figure)
    return [out_dir / name for name in OUTPUT_FILES]


def run_diagnose(args: argparse.Namespace) -> int:
    """``diagnose``: fit, summarise, plot and compare; print the summary."""
    # ArviZ, pandas and the sampler load here, not when the command line is built
    import pandas as pd

    from inference.diagnostic_plots import PPC_BAND, grid_ppc, ppc_coverage
    from inference.diagnostics import run_diagnostics

    check_output_folder(args.out, "--out", files=OUTPUT_FILES)  # before minutes of MCMC
    log = read_step_log(args.log)
    episodes, episode_ids, labels = step_log_to_episodes(log)
    n_occupants = args.occupant_count
    if n_occupants is None:
        if labels is None:
            raise ValueError(
                f"--occupant-count: required, the log {args.log} has no 'occupant' column to count "
                "occupants from"
            )
        n_occupants = len(set(labels))
    config = NutsConfig(
        num_chains=args.chains,
        num_draws=args.draws,
        num_warmup=args.warmup,
        max_tree_depth=args.max_tree_depth,
        chain_method=args.chain_method,
        progress_bar=not args.no_progress,
    )
    grid, source = readings_grid(args.readings, episodes, args.log)
    key_fit, key_ppc = jax.random.split(jax.random.key(args.seed))
    result = run_diagnostics(key_fit, episodes, episode_ids, n_occupants, config, grid)
    ppc = None if grid is None else grid_ppc(key_ppc, result.posterior, episodes, grid)
    written = write_outputs(result, key_ppc, episodes, args.out, ppc)
    with pd.option_context("display.width", 120, "display.max_rows", None):
        print(result.summary.round(3).to_string())
        print()
        print(result.loo.round(2).to_string())
    worst = float(result.summary["r_hat"].max())
    verdict = "converged" if worst <= 1.01 else "NOT converged (r_hat > 1.01): run longer"
    print(f"\nmax r_hat {worst:.4f}: {verdict}")
    print(describe_readings(grid, source))
    if grid is not None:
        print("model: daily aims (one aim per episode and activity, readings in cells around it)")
        inside, total = ppc_coverage(ppc)
        print(
            f"PPC: {inside} of {total} grid points with data ({inside / max(total, 1):.0%}) "
            f"inside the replicates' {PPC_BAND:.0%} band"
        )
    print(f"wrote {', '.join(str(path) for path in written)}")
    return 0


def add_parser(subparsers) -> None:
    """Register the ``diagnose`` subcommand."""
    parser = subparsers.add_parser(
        "diagnose",
        help="NUTS posterior of the occupants' preferences from a step log, with diagnostics",
        description=(
            "Fit the occupant model by NUTS to the logged episodes (who was home is unknown and "
            "marginalised), then write ArviZ summaries (r_hat, ESS), trace, posterior and "
            "posterior predictive plots, and a LOO comparison of per-activity (12d) against "
            "per-episode (4d) preferences."
        ),
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("log", metavar="LOG.csv", help="step log to diagnose")
    parser.add_argument("--out", required=True, metavar="DIR", help="folder for the outputs")
    parser.add_argument(
        "--occupant-count",
        type=_positive_int,
        default=None,
        metavar="N",
        help="number of occupants (default: distinct names in the log's 'occupant' column)",
    )
    defaults = NutsConfig()  # the sampler's settings default to the library's
    parser.add_argument(
        "--chains", type=_positive_int, default=defaults.num_chains,
        help="chains (default %(default)s)",
    )  # fmt: skip
    parser.add_argument(
        "--draws", type=_positive_int, default=defaults.num_draws,
        help="kept draws per chain (default %(default)s)",
    )  # fmt: skip
    parser.add_argument(
        "--warmup", type=_positive_int, default=defaults.num_warmup,
        help="warm-up draws per chain (default %(default)s)",
    )  # fmt: skip
    parser.add_argument(
        "--max-tree-depth", type=_positive_int, default=defaults.max_tree_depth, metavar="D",
        help="deepest NUTS trajectory tree, at most 2**D - 1 leapfrog steps per draw (default "
        "%(default)s); a smaller D bounds the time of a quick look at a slowly mixing posterior",
    )  # fmt: skip
    parser.add_argument("--seed", type=int, default=0, help="PRNG seed (default 0)")
    parser.add_argument(
        "--chain-method",
        choices=CHAIN_METHODS,
        default=defaults.chain_method,
        help="run chains one after another (default, fastest on CPU) or vectorised",
    )
    add_readings_argument(parser)
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    parser.set_defaults(run=run_diagnose)
