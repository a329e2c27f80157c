"""Every shipped checkpoint (results/synthetic/checkpoints) records a config of the current schema: read with the
retired-key path turned into an error (``history=False``: a retired key or value raises, as in a user's config), it
loads; unpacking it, as the quickstart does, logs no "retired" line; and its manifest entry is its SHA-256."""

from __future__ import annotations

import logging
from pathlib import Path

import pytest

from udga.engine.checkpoint import load_checkpoint
from udga.engine.schema import config_from_dict
from udga.results.release import read_manifest, unpack_release, verify_release

ROOT = Path(__file__).resolve().parents[1]
RELEASES = ROOT / "results" / "synthetic" / "checkpoints"
ENTRIES = sorted(read_manifest(RELEASES)["files"].items())


def test_every_shipped_file_is_in_the_manifest() -> None:
    assert {e["file"] for _, e in ENTRIES} == {p.name for p in RELEASES.glob("*.pt")} and len(ENTRIES) >= 4


@pytest.mark.parametrize("name,entry", ENTRIES, ids=[n for n, _ in ENTRIES])
def test_shipped_checkpoint_config_has_no_retired_key_or_value(name: str, entry: dict, tmp_path: Path) -> None:
    path = RELEASES / entry["file"]
    assert verify_release(path)["sha256"] == entry["sha256"]
    ckpt = load_checkpoint(path)
    cfg = config_from_dict(ckpt["config"], origin=str(path), history=False)  # raises on any retired key or value
    assert cfg.train.seed == entry["seed"] and ckpt["release"]["name"] == name
    logger = logging.getLogger("udga.config")
    records: list[logging.LogRecord] = []
    handler = logging.Handler(logging.DEBUG)
    handler.emit = records.append  # type: ignore[method-assign]
    logger.addHandler(handler)
    level, logger.level = logger.level, logging.DEBUG
    try:
        unpack_release(path, tmp_path / name)
    finally:
        logger.removeHandler(handler)
        logger.setLevel(level)
    assert not [r.getMessage() for r in records if "retired" in r.getMessage()]
    assert (tmp_path / name / "config.yaml").is_file()
