"""The ``robofish`` command line.

Each sub-command lives in ``robofish_mj/commands/<name>.py`` and provides
``register(subparsers)``, which adds its parser and sets ``func`` (a callable
taking the parsed args and returning an exit code). ``MUJOCO_GL`` is set here
before anything imports mujoco. Errors a user can fix (``ValueError``,
``OSError`` such as a missing file, an unwritable folder or a full disk,
``UserError`` of ``commands._common`` such as a missing GL library or ffmpeg) print one line and exit
with status 2; a ``RuntimeError``
(e.g. a diverged simulation) prints one line and exits with 1; no traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

# Headless rendering: EGL unless the user chose otherwise. Must precede any mujoco import.
os.environ.setdefault("MUJOCO_GL", "egl")

from .commands._common import UserError  # noqa: E402,F401 - re-exported: robofish_mj.cli.UserError stays importable

# Sub-command modules, in the order ``robofish --help`` lists them.
COMMANDS = (
    "swim",
    "fit_links",
    "step",
    "track",
    "envelope",
    "sweep",
    "optimize",
    "bench",
    "compare",
    "render",
    "reproduce",
)


class Parser(argparse.ArgumentParser):
    """argparse with a one-line error message (exit status 2)."""

    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="robofish",
        description="A biomimetic robotic carp in MuJoCo (Koca et al., Appl. Sci. 2018).",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMANDS:
        importlib.import_module(f"robofish_mj.commands.{name}").register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (UserError, ValueError, OSError) as exc:  # OSError: FileNotFoundError, PermissionError, a full disk
        print(f"robofish {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except RuntimeError as exc:  # e.g. plant.DivergenceError: what happened, when; not the user's input
        print(f"robofish {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except Exception as exc:  # mujoco.FatalError (an engine error) is not a RuntimeError
        if type(exc).__name__ != "FatalError":
            raise
        print(f"robofish {args.command}: MuJoCo error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"robofish {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
