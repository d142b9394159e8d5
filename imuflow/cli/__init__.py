"""The ``imuflow`` command: one verb per module of this package.

Each verb module defines ``register(subparsers)``, which adds its parser and sets
``func`` to a function taking the parsed arguments and returning the exit status. A user's
mistake (a bad file, a wrong field) is reported in one clear message and exit status 2, never a
traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from imuflow.errors import UserInputError

VERBS = ["run", "check", "graph", "services", "status", "topic", "simulate", "replay", "record",
         "info", "allan", "spectrum", "filter", "denoise", "export", "mavlink_emulate", "experiment",
         "schema", "certs", "fleet"]


class UserError(Exception):
    """A mistake of the user's: printed as ``imuflow: <message>``, exit status 2."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="imuflow",
        description="A real-time dataflow for MEMS IMU signals: sources, prefilter, wavelet "
                    "de-noising, Allan monitoring and GNSS/INS fusion as processes over Zenoh, "
                    "wired by a pipeline file and logged to Rerun.",
        epilog="Start with: imuflow run pipeline.yaml   (see README.md)")
    sub = parser.add_subparsers(dest="verb", metavar="VERB")
    for verb in VERBS:
        try:
            module = importlib.import_module(f"imuflow.cli.{verb}")
        except ModuleNotFoundError as e:
            if e.name == f"imuflow.cli.{verb}":
                continue  # verb not built yet
            raise
        module.register(sub)
    return parser


PASS_THROUGH = {"mavlink-emulate": "imuflow.io.emulator"}
"""Verbs whose module parses its own arguments (``main(argv)``)."""


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] in PASS_THROUGH:
        return int(importlib.import_module(PASS_THROUGH[argv[0]]).main(argv[1:]) or 0)
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except (UserError, UserInputError) as e:
        print(f"imuflow: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("imuflow: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":
    sys.exit(main())
