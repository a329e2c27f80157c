"""Shared command-line parsing for the tools: one convention for every tool that reads a config,

    python tools/<tool>.py [CONFIG] [key=value ...] [--options]      (or --config CONFIG)

the config first or anywhere among the overrides, which are hydra-grammar ``key=value`` items
(:mod:`udga.config.overrides`); errors are one line and exit code 2 (:func:`run_cli`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Callable, Optional, Sequence

import torch

from udga.config import ConfigError, OVERRIDE_USAGE
from udga.data.formats.io import DataFileError
from udga.engine.checkpoint import CheckpointError
from udga.engine.trainer import NonFiniteLossError, TrainingInterrupted
from udga.portable import apply_torch

REPO_ROOT = Path(__file__).resolve().parents[2]
CONFIG_SUFFIXES = (".yaml", ".yml")


def split_overrides(parser: argparse.ArgumentParser, items: Sequence[str]) -> list[str]:
    """Check that every trailing argument is ``key=value``; exit with the usage line otherwise."""
    for item in items:
        if "=" not in item or item.startswith("="):
            parser.error(f"bad override {item!r}: {OVERRIDE_USAGE}")
    return list(items)


def add_config_arguments(parser: argparse.ArgumentParser, default: Optional[str] = None, what: str = "YAML config") -> None:
    """Add the convention's arguments: the positional ``[CONFIG] key=value ...`` list and ``--config``."""
    shown = f" (default {default})" if default else ""
    parser.add_argument("--config", dest="config_option", default=None, metavar="CONFIG",
                        help=f"the {what}{shown}; also accepted as the first positional argument")
    parser.add_argument("positional", nargs="*", metavar="[CONFIG] key=value",
                        help=f"the {what}, then dotted overrides in hydra's grammar, e.g. optim.lr=1e-4 data.input_size=[128,352]")
    parser.set_defaults(config_default=default)


def resolve_config(path: str) -> Path:
    """``path`` as given when it exists; a relative one not found in the current directory is
    looked up under the repository root (so the shipped configs work from any directory).

    Raises:
        FileNotFoundError: naming every place looked in.
    """
    given = Path(path)
    if given.is_file():
        return given
    tried = [given.resolve()]
    if not given.is_absolute():
        in_repo = REPO_ROOT / given
        if in_repo.is_file():
            return in_repo
        tried.append(in_repo)
    raise FileNotFoundError(f"config not found: {path} (looked for {' and '.join(str(t) for t in tried)})")


def _config_items(args: argparse.Namespace) -> list[str]:
    """The positional items of :func:`add_config_arguments` that name a config (a ``.yaml`` / ``.yml`` file or an
    existing file), not ``key=value``."""
    return [a for a in args.positional if "=" not in a and (a.endswith(CONFIG_SUFFIXES) or Path(a).is_file())]


def names_config(args: argparse.Namespace) -> bool:
    """Whether the command line names a config (``--config`` or a positional config), before it is looked up."""
    return bool(args.config_option or _config_items(args))


def config_and_overrides(parser: argparse.ArgumentParser, args: argparse.Namespace,
                         required: bool = True) -> tuple[Optional[str], list[str]]:
    """The config file (``--config``, else the positional item that names a ``.yaml`` / ``.yml`` file or an
    existing file, else the tool's default) and the overrides of :func:`add_config_arguments`.

    Exits through ``parser.error`` (code 2) on two configs, a missing required config, a config that is
    not found, or an item that is neither a config nor ``key=value``.
    """
    files = _config_items(args)
    overrides = split_overrides(parser, [a for a in args.positional if a not in files])
    given = [*([args.config_option] if args.config_option else []), *files]
    if len(given) > 1:
        parser.error(f"more than one config: {', '.join(given)}")
    config = given[0] if given else args.config_default
    if config is None:
        if required:
            parser.error("a config is needed: CONFIG [key=value ...] (or --config CONFIG)")
        return None, overrides
    try:
        return str(resolve_config(config)), overrides
    except FileNotFoundError as err:
        parser.error(str(err))
    return None, overrides  # not reached: parser.error exits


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
    3 non-finite loss (the NaN guard), 128 + the signal when interrupted (a checkpoint was saved: 130 Ctrl-C,
    143 SIGTERM, 138 SIGUSR1).
    ``--debug`` anywhere in the arguments (taken out before ``main`` sees them) re-raises
    instead, with the traceback.
    """

    user_errors = (ConfigError, ValueError, CheckpointError, DataFileError, FileNotFoundError, FileExistsError,
                   IsADirectoryError, NotADirectoryError)
    apply_torch(torch)  # UDGA_PORTABLE=1: deterministic algorithms, one thread, no oneDNN
    args = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in args
    args = [a for a in args if a != "--debug"]
    try:
        return main(args) or 0
    except (*user_errors, TrainingInterrupted, NonFiniteLossError, KeyboardInterrupt) as err:
        if debug:
            raise
        if isinstance(err, TrainingInterrupted):
            fail(f"{err}: {err.checkpoint}" if err.checkpoint else str(err), 128 + err.signum)
        if isinstance(err, KeyboardInterrupt):
            fail("interrupted", 130)
        fail(one_line(err), 3 if isinstance(err, NonFiniteLossError) else 2)
    return 0
