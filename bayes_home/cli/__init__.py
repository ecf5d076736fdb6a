"""The ``bayes-home`` command line: one module per subcommand, each with ``add_parser``."""

import argparse
import sys

from bayes_home import __version__


def _subcommand_modules():
    """The modules that define subcommands, imported lazily so ``--help`` stays fast."""
    from bayes_home.cli import bench, diagnose, identify, report, reproduce, simulate

    return [simulate, identify, diagnose, reproduce, report, bench]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="bayes-home",
        description=(
            "Personalised thermal comfort in smart homes that cannot see who is home. "
            "Simulate PMV-driven occupants, estimate who is present from the temperature and "
            "humidity they settle on, and diagnose the probabilistic model."
        ),
        epilog="Run 'bayes-home COMMAND --help' for the options of one command.",
    )
    parser.add_argument("--version", action="version", version=f"bayes-home {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module in _subcommand_modules():
        module.add_parser(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except (ValueError, FileNotFoundError) as error:
        print(f"bayes-home {args.command}: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"bayes-home {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
