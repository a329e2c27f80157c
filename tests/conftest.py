"""Test-session settings: the readers' frame-index cache lives in a temporary folder of this session
(``UDGA_INDEX_CACHE``, inherited by the tools the tests start), never in the user's cache folder."""

from __future__ import annotations

import os
import shutil
import tempfile

_INDEX_CACHE = tempfile.mkdtemp(prefix="udga-test-index-")
os.environ["UDGA_INDEX_CACHE"] = _INDEX_CACHE


def pytest_sessionfinish(session, exitstatus) -> None:  # noqa: ARG001 - pytest hook signature
    shutil.rmtree(_INDEX_CACHE, ignore_errors=True)
