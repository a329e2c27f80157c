"""The tools' one command-line convention (udga.engine.cli): [CONFIG] key=value ... or --config CONFIG."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import pytest

from udga.engine.cli import REPO_ROOT, add_config_arguments, config_and_overrides, one_line

DG = "configs/synthetic/lyft2nusc_dg.yaml"


def parse(argv, default=None, required=True):
    parser = argparse.ArgumentParser(prog="tool")
    add_config_arguments(parser, default=default)
    parser.add_argument("--split")
    return config_and_overrides(parser, parser.parse_intermixed_args(argv), required=required)


def test_the_config_is_positional_or_an_option_anywhere_among_the_overrides(monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)  # relative configs are found under the repository root from any directory
    want = str(REPO_ROOT / DG)
    assert parse([DG, "optim.lr=1e-4"]) == (want, ["optim.lr=1e-4"])
    assert parse(["optim.lr=1e-4", DG, "--split", "5pct", "train.seed=1"]) == (want, ["optim.lr=1e-4", "train.seed=1"])
    assert parse(["--config", DG, "optim.lr=1e-4"]) == (want, ["optim.lr=1e-4"])
    assert parse(["optim.lr=1e-4"], default=DG) == (want, ["optim.lr=1e-4"])
    assert parse([], required=False) == (None, [])
    local = tmp_path / "mine.yaml"
    local.write_text("{}\n")
    assert parse(["mine.yaml"]) == ("mine.yaml", [])  # the current directory first


@pytest.mark.parametrize("argv, message", [
    ([DG, "--config", DG], "more than one config"),
    ([], "a config is needed"),
    (["configs/none.yaml"], "config not found: configs/none.yaml"),
    ([DG, "optim.lr"], "bad override 'optim.lr'"),
])
def test_bad_command_lines_exit_2_with_one_line(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_info:
        parse(argv)
    assert exit_info.value.code == 2 and message in capsys.readouterr().err


def test_one_line_unwraps_a_dataloader_worker_error():
    wrapped = OSError("Caught DataFileError in DataLoader worker process 0.\nOriginal Traceback (most recent call last):\n"
                      '  File "x.py", line 1, in f\n    raise X\nudga.data.formats.io.DataFileError: frame ab12: corrupt '
                      "or unreadable image: /d/a.jpg (set data.skip_missing=true to skip such frames)\n")
    assert one_line(wrapped) == ("frame ab12: corrupt or unreadable image: /d/a.jpg "
                                 "(set data.skip_missing=true to skip such frames)")
    assert one_line(ValueError("two\nlines")) == "two lines" and one_line(KeyError()) == "KeyError"
    assert os.path.isfile(Path(REPO_ROOT) / DG)
