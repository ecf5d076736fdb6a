"""The identify benchmark script runs with tiny arguments and prints one line per episode length."""

from experiments.bench_identify import main


def test_the_benchmark_prints_rows_per_second(capsys):
    assert main(["--rows", "12", "--episode-rows", "3", "2", "--repeats", "1"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split(":")[0] for line in lines] == [
        "12 rows as 4 episodes",
        "12 rows as 6 episodes",
    ]
    assert all("rows_per_s" in line for line in lines)
