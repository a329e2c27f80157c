"""The config layer's error type and the override usage line (shared by the loader and the override parser)."""

from __future__ import annotations

__all__ = ["ConfigError", "OVERRIDE_USAGE", "CLI_SOURCE"]

OVERRIDE_USAGE = "usage: key.sub=value (for example optim.lr=1e-4 data.source.root=/data/nuscenes)"
CLI_SOURCE = "<command line>"


class ConfigError(ValueError):
    """A configuration problem; the message names the key and where it came from."""
