"""One logging format for the whole project. Library code logs; it never prints.

The handlers :func:`setup_logging` installs print a message once per process: a record whose level, logger and
text were already printed is dropped (:class:`OnceFilter`), so a warning raised by every dataset build or every
evaluation of a run reads as one line. Loggers' own handlers (pytest's ``caplog``) still see every record."""

from __future__ import annotations

import logging
import os
import sys

LOG_FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"
DATE_FORMAT = "%Y-%m-%d %H:%M:%S"
_HANDLER_NAME = "udga-handler"


class OnceFilter(logging.Filter):
    """Passes a record only the first time its (level, logger name, formatted message) is seen by this filter."""

    def __init__(self) -> None:
        super().__init__()
        self._seen: set[int] = set()

    def filter(self, record: logging.LogRecord) -> bool:
        key = hash((record.levelno, record.name, record.getMessage()))
        if key in self._seen:
            return False
        self._seen.add(key)
        return True


_ONCE = OnceFilter()  # the console's, one per process: a second setup_logging call keeps what was printed


def setup_logging(level: int | str = logging.INFO, log_file: str | os.PathLike | None = None) -> logging.Logger:
    """Configure the ``udga`` logger: one stream handler (stderr) and optionally a file.

    Idempotent: calling it again replaces the handlers it installed before. Each handler prints a message once
    per process (:class:`OnceFilter`: the console's kept across calls, each log file's its own).
    """
    logger = logging.getLogger("udga")
    logger.setLevel(level)
    for handler in list(logger.handlers):
        if getattr(handler, "name", None) in (_HANDLER_NAME, _HANDLER_NAME + "-file"):
            logger.removeHandler(handler)
            handler.close()
    formatter = logging.Formatter(LOG_FORMAT, DATE_FORMAT)
    stream = logging.StreamHandler(sys.stderr)
    stream.set_name(_HANDLER_NAME)
    stream.setFormatter(formatter)
    stream.addFilter(_ONCE)
    logger.addHandler(stream)
    if log_file is not None:
        file_handler = logging.FileHandler(log_file, encoding="utf-8")
        file_handler.set_name(_HANDLER_NAME + "-file")
        file_handler.setFormatter(formatter)
        file_handler.addFilter(OnceFilter())
        logger.addHandler(file_handler)
    logger.propagate = False
    return logger


def get_logger(name: str) -> logging.Logger:
    """A logger under the ``udga`` hierarchy (``get_logger(__name__)``)."""
    if not name.startswith("udga"):
        name = f"udga.{name}"
    return logging.getLogger(name)
