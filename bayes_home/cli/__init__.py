"""The ``bayes-home`` command line: one module per subcommand, each with ``add_parser``."""

import argparse
import os
import sys

from bayes_home import __version__
from bayes_home.compilation_cache import use_for_jax


def _subcommand_modules():
    """The modules that define subcommands, imported lazily so ``--help`` stays fast."""
    from bayes_home.cli import bench, diagnose, identify, occupants, report, reproduce, simulate

    return [simulate, occupants, identify, diagnose, reproduce, report, bench]


class _OneLineErrors(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr (exit 2), pointing at --help."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def _quiet_broken_pipe() -> int:
    """The reader of stdout went away (``… | head``): stop quietly as Unix tools do (the shell's
    128 + SIGPIPE status), with stdout pointed at /dev/null so the exit flush cannot fail."""
    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return 141


def _os_error_message(error: OSError) -> str:
    if error.filename is not None and error.strerror:
        return f"{error.filename}: {error.strerror}"
    return str(error)


def build_parser() -> argparse.ArgumentParser:
    parser = _OneLineErrors(
        prog="bayes-home",
        description=(
            "Personalised thermal comfort in smart homes that cannot see who is home. "
            "Simulate PMV-driven occupants, estimate who is present from the temperature and "
            "humidity they settle on, and diagnose the probabilistic model."
        ),
        epilog="Run 'bayes-home COMMAND --help' for the options of one command.",
    )
    parser.add_argument("--version", action="version", version=f"bayes-home {__version__}")
    # A command that times its own compilation (bench) sets this False: a program loaded from
    # the compilation cache would read as compiled.
    parser.set_defaults(compilation_cache=True)
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module in _subcommand_modules():
        module.add_parser(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.compilation_cache:  # a second run of a command loads what the first compiled
        use_for_jax()
    try:
        code = int(args.run(args) or 0)
        sys.stdout.flush()  # a closed pipe shows here, not at exit
        return code
    except BrokenPipeError:
        return _quiet_broken_pipe()
    except ValueError as error:
        print(f"bayes-home {args.command}: error: {error}", file=sys.stderr)
        return 2
    except OSError as error:  # a file that is missing, unreadable or unwritable: name it
        print(f"bayes-home {args.command}: error: {_os_error_message(error)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"bayes-home {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
