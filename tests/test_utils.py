"""seed_everything and the logging setup."""

from __future__ import annotations

import logging
import random

import numpy as np
import torch

from udga.utils import get_logger, seed_everything, setup_logging


def draw():
    return random.random(), float(np.random.rand()), float(torch.rand(()))


def test_seed_everything_repeats_every_generator():
    seed_everything(123)
    a = draw()
    seed_everything(123)
    assert draw() == a
    seed_everything(124)
    assert draw() != a


def test_one_format_and_idempotent(tmp_path, capsys):
    log_file = tmp_path / "run.log"
    setup_logging(logging.INFO, log_file)
    setup_logging(logging.INFO, log_file)  # no duplicated handlers
    get_logger("udga.test").info("hello %d", 42)
    text = log_file.read_text()
    assert text.count("hello 42") == 1
    assert " INFO udga.test: hello 42" in text
    assert get_logger("x").name == "udga.x"


def test_the_tools_logging_prints_a_message_once_per_process(tmp_path):
    import subprocess
    import sys

    code = ("import logging; from udga.utils import get_logger, setup_logging\n"
            f"setup_logging(logging.INFO, {str(tmp_path / 'a.log')!r})\n"
            "log = get_logger('udga.test')\n"
            "for i in range(3): log.warning('the same warning'); log.info('step %d', i % 2)\n"
            "setup_logging(logging.INFO)\n"  # a second setup keeps what the console printed
            "log.warning('the same warning'); log.error('the same warning')\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    lines = proc.stderr.splitlines()
    assert len(lines) == 4 and sum("WARNING udga.test: the same warning" in line for line in lines) == 1
    assert sum(line.endswith("step 0") for line in lines) == 1 and sum(line.endswith("step 1") for line in lines) == 1
    assert lines[-1].endswith("ERROR udga.test: the same warning")  # another level is another message
    text = (tmp_path / "a.log").read_text()  # the file got each message once as well, although stderr printed it first
    assert text.count("the same warning") == 1 and text.count("step 0") == 1
