"""Property-based fuzz of the arguments of ``reproduce``, ``diagnose``, ``bench`` and ``report``
(issue 12; ``simulate``, ``identify`` and ``fit-pool`` have fuzz tests of their own).

The expensive work behind each command (the experiments, NUTS, the benchmarks) is replaced by a
stub that records the call, so an example checks the argument handling only: for any generated
command line the command either reaches its work with the arguments accepted (exit 0) or refuses
them with exit 2 and one line on stderr, never a traceback, and leaves no file behind.
"""

import contextlib
import io
from pathlib import Path

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from bayes_home import cli
from bayes_home.cli import bench
from inference import diagnostics

MAX_EXAMPLES = 150  # argument handling only (the work is stubbed): about a second in all

VALUES = st.one_of(
    st.sampled_from(["0", "1", "2", "5", "-1", "2.5", "nan", "x", "", "99999999999999999999"]),
    st.integers(-(2**40), 2**40).map(str),
    st.text(alphabet="ab1-.", max_size=4),
)
PATHS = st.sampled_from(["log.csv", "missing.csv", "a_file", "folder", "new_folder", "a_file/x"])
OPTIONS = {
    "reproduce": [
        "--occupant-counts", "--seeds", "--out", "--resume", "--train-episodes",
        "--test-episodes", "--occupant-episodes", "--no-progress", "--config",
    ],
    "diagnose": [
        "--out", "--occupant-count", "--chains", "--draws", "--warmup", "--seed",
        "--chain-method", "--no-progress",
    ],
    "bench": ["--homes", "--repeats", "--filter-homes", "--skip-training", "--json"],
    "report": [],
}  # fmt: skip


class Reached(Exception):
    """The command accepted its arguments and started its work."""


@pytest.fixture
def stubbed(monkeypatch, tmp_path):
    """Every command's work replaced by ``Reached``; a folder with a log, a file and a folder."""
    import experiments.exp_a
    import experiments.exp_bc

    def reached(*args, **kwargs):
        raise Reached

    monkeypatch.setattr(experiments.exp_a, "run_exp_a", reached)
    monkeypatch.setattr(experiments.exp_bc, "run_neural_experiment", reached)
    monkeypatch.setattr(diagnostics, "run_diagnostics", reached)
    for name in ("frozen_throughput", "training_throughput", "filter_throughput"):
        monkeypatch.setattr(bench, name, reached)
    (tmp_path / "log.csv").write_text(
        "episode,activity,temperature,humidity,occupant\n0,0,22,50,a\n0,1,23,50,a\n"
    )
    (tmp_path / "a_file").write_text("not a folder\n")
    (tmp_path / "folder").mkdir()
    monkeypatch.chdir(tmp_path)
    return tmp_path


def _files(folder: Path) -> set[Path]:
    return {path for path in folder.rglob("*") if path.is_file()}


@st.composite
def command_lines(draw):
    command = draw(st.sampled_from(sorted(OPTIONS)))
    words = [command]
    if command == "reproduce":
        words.append(draw(st.sampled_from(["exp-a", "exp-b", "exp-c", "all", "exp-d"])))
    if command in ("diagnose", "report"):
        words.append(draw(PATHS))
    if command == "diagnose" and draw(st.booleans()):
        words += ["--out", draw(PATHS)]  # required: often given, so that some lines are valid
    for option in draw(st.lists(st.sampled_from(OPTIONS[command] or ["--x"]), max_size=4)):
        words.append(option)
        path_like = option in ("--out", "--config")
        values = draw(st.lists(PATHS if path_like else VALUES, min_size=0, max_size=2))
        words += values
    return words


@settings(
    max_examples=MAX_EXAMPLES,
    deadline=None,
    derandomize=True,  # the same examples on every run
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(words=command_lines())
def test_any_command_line_is_accepted_or_refused_in_one_line(stubbed, words):
    before = _files(stubbed)
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        try:
            code = cli.main(words)
        except Reached:
            code = 0
        except SystemExit as exit_:  # argparse refuses the command line
            code = exit_.code
    message = stderr.getvalue()
    event(f"{words[0]}: {'reached its work' if code == 0 else f'exit {code}'}")
    assert "Traceback" not in message, (words, message)
    assert code in (0, 2), (words, code, message)
    if code == 2:
        lines = [line for line in message.splitlines() if line.strip()]
        assert len(lines) == 1, (words, message)
    assert _files(stubbed) == before, words  # no output, partial or whole, is left behind
