"""Command line: ``designrl <command> [key=value ...]``.

Composes ``conf/`` with the user's overrides into the typed ``AppConfig`` (which validates
every key, type and option value), runs the command, and turns every ``UsageError`` into one
line on stderr with exit code 2. ``designrl <command> --help`` prints the command's keys;
``designrl <command> --cfg job`` prints the composed config, as Hydra applications do.
Quick commands use Hydra's compose API, so they create no output folders.
"""

from __future__ import annotations

import importlib
import logging
import os
import sys
from collections.abc import Sequence

from designrl.apps.help import BENCHMARK_HELP, COMMANDS, MULTIRUN_FLAGS, command_help, usage
from designrl.config.loading import check_config, compose_config, to_app_config, to_yaml
from designrl.errors import ServiceError, Stopped, UsageError

CFG_KINDS = ("job",)


def _print_config(command: str, args: list[str]) -> int:
    """``--cfg job``: the composed config of the command with the given overrides."""
    at = args.index("--cfg")
    kind = args[at + 1] if at + 1 < len(args) else "(none)"
    if kind not in CFG_KINDS:
        raise UsageError(f"--cfg {kind}: allowed: {', '.join(CFG_KINDS)}")
    rest = args[:at] + args[at + 2 :]
    if command == "bench" and rest and "=" not in rest[0]:
        rest = rest[1:]  # the benchmark's name
    if command == "urdf" and rest and "=" not in rest[0]:
        rest = rest[1:]  # the output folder
    rest = [a for a in rest if a not in ("-m", "--multirun")]
    composed = compose_config(rest)
    to_app_config(composed)  # a config the command would refuse is refused here too
    print(to_yaml(composed), end="")
    return 0


def _dispatch(args: list[str]) -> int:
    name = args[0]
    if name not in COMMANDS:
        raise UsageError(f"unknown command {name!r} (allowed: {', '.join(COMMANDS)})")
    rest = args[1:]
    if "-h" in rest or "--help" in rest:
        topic = rest[0] if name == "bench" and rest and rest[0] in BENCHMARK_HELP else None
        print(command_help(name, [a for a in rest if "=" in a], benchmark=topic))
        return 0
    if "--cfg" in rest:
        return _print_config(name, rest)
    if COMMANDS[name].checked_first and not any(flag in rest for flag in MULTIRUN_FLAGS):
        check_config(rest)
    # Imported here, not at the top: each command loads only what it uses (Ray, torch,
    # MLflow, PyBullet cost seconds between them).
    module = importlib.import_module(f"designrl.apps.commands.{COMMANDS[name].module}")
    return int(module.run(rest))


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``designrl`` console script."""
    args = list(sys.argv[1:] if argv is None else argv)
    # MLflow and Alembic announce store creation at INFO on stderr; errors must stay one line.
    os.environ.setdefault("MLFLOW_LOGGING_LEVEL", "WARNING")
    for name in ("mlflow", "alembic"):
        logging.getLogger(name).setLevel(logging.WARNING)
    if not args or args[0] in ("-h", "--help", "help"):
        print(usage())
        return 0 if args else 2
    try:
        return _dispatch(args)
    except UsageError as error:
        print(f"designrl: error: {error}", file=sys.stderr)
        return 2
    except ServiceError as error:
        print(f"designrl: error: {error}", file=sys.stderr)
        return 1
    except Stopped as stopped:
        print(f"designrl: {stopped}", file=sys.stderr)
        return stopped.exit_code
    except KeyboardInterrupt:
        print("designrl: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into `head`: stop quietly
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - nothing may be written after this
        return 0


if __name__ == "__main__":
    sys.exit(main())
