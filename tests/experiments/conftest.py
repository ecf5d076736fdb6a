"""A tiny Experiment A run shared by the runner and CLI tests (compiled once per session).

Occupants train as in the paper (350 episodes, the compiled chunk other tests share), but the
POSHS trains 20 episodes and tests 10 per occupant, with one seed and N = 2 only; the two cells
(d_0.25 and d_0.50, both 12d) have the same shapes, so one compiled POSHS serves both.
"""

import pytest

from experiments.exp_a import ExpAConfig, Variant, run_exp_a

TINY_TRAIN_EPISODES = 20  # POSHS training episodes: enough for the pool to settle on two entries
TINY_TEST_EPISODES = 10  # test episodes per occupant


@pytest.fixture(scope="session")
def tiny_config() -> ExpAConfig:
    return ExpAConfig(
        seeds=1,
        train_episodes=TINY_TRAIN_EPISODES,
        test_episodes=TINY_TEST_EPISODES,
        variants=(
            Variant("poshs", 0.25, "12d", (2,)),
            Variant("poshs_d050", 0.50, "12d", (2,)),
        ),
    )


@pytest.fixture(scope="session")
def tiny_run(tiny_config, tmp_path_factory):
    """(output folder, summary, printed lines) of one uninterrupted tiny run."""
    out = tmp_path_factory.mktemp("exp_a_full")
    printed = []
    summary = run_exp_a(tiny_config, out, progress=False, echo=printed.append)
    return out / "exp_a", summary, printed
