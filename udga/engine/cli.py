"""Shared command-line parsing for the tools: a config path plus dotted overrides."""

from __future__ import annotations

import argparse
import sys
from typing import Callable, Optional, Sequence

from udga.config import OVERRIDE_USAGE, ConfigError


def split_overrides(parser: argparse.ArgumentParser, items: Sequence[str]) -> list[str]:
    """Check that every trailing argument is ``key=value``; exit with the usage line otherwise."""
    for item in items:
        if "=" not in item or item.startswith("="):
            parser.error(f"bad override {item!r}: {OVERRIDE_USAGE}")
    return list(items)


def fail(message: str, code: int = 2) -> None:
    """Report a user error on stderr without a stack trace and exit."""
    sys.stderr.write(f"error: {message}\n")
    raise SystemExit(code)


def one_line(err: BaseException) -> str:
    """The message of ``err`` as one line. An error re-raised from a DataLoader worker carries the
    worker's traceback in its message ("Caught X in DataLoader worker process 0. Original
    Traceback ..."): its last line is the original message, without the exception's module path."""
    text = str(err).strip()
    if "Original Traceback" in text:
        last = [line for line in text.splitlines() if line.strip()][-1].strip()
        head, sep, rest = last.partition(": ")
        text = rest if sep and "." in head and " " not in head else last
    return " ".join(text.split()) or type(err).__name__


def run_cli(main: Callable[[Sequence[str]], Optional[int]], argv: Optional[Sequence[str]] = None) -> int:
    """Run a tool's ``main(argv)``; user errors become one clear line on stderr.

    Exit codes: 2 bad input (config, data file (missing, corrupt, wrong size: the message names
    the frame and the file), missing/incompatible checkpoint, refused work dir, bad device),
    3 non-finite loss (the NaN guard), 130 interrupted (a checkpoint was saved).
    ``--debug`` anywhere in the arguments (taken out before ``main`` sees them) re-raises
    instead, with the traceback.
    """
    from udga.data.formats.io import DataFileError
    from udga.engine.checkpoint import CheckpointError
    from udga.engine.trainer import NonFiniteLossError, TrainingInterrupted

    user_errors = (ConfigError, ValueError, CheckpointError, DataFileError, FileNotFoundError, FileExistsError,
                   IsADirectoryError, NotADirectoryError)
    args = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in args
    args = [a for a in args if a != "--debug"]
    try:
        return main(args) or 0
    except (*user_errors, TrainingInterrupted, NonFiniteLossError, KeyboardInterrupt) as err:
        if debug:
            raise
        if isinstance(err, TrainingInterrupted):
            fail(f"{err}: {err.checkpoint}" if err.checkpoint else str(err), 130)
        if isinstance(err, KeyboardInterrupt):
            fail("interrupted", 130)
        fail(one_line(err), 3 if isinstance(err, NonFiniteLossError) else 2)
    return 0
