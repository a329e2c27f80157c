"""Typed, strict YAML configuration.

Entry point: :func:`load_config`. Configs are YAML files that may name their bases with
``base:`` (one file or a list of files, none of which has a ``base:`` of its own: inheritance
is one level deep), with dotted overrides from the command line. Unknown keys and wrongly
typed values are errors that name the key, the file it came from and the closest
valid keys.
"""

from __future__ import annotations

import copy
import logging
import os
from typing import Any, Sequence

from udga.config.loader import (
    OVERRIDE_USAGE,
    ConfigError,
    apply_overrides,
    dump_yaml,
    from_tree,
    read_yaml_tree,
    retire_keys,
    to_tree,
)
from udga.config.loader import _fail as _key_error

logger = logging.getLogger(__name__)  # stdlib: config sits below udga.utils

# values that existed once, with the value that now does the same: an error in a user's config, replaced
# (and logged) in an older run's resolved config
RETIRED_VALUES = {
    "adapters.method": {"none": "full_ft"},  # both injected nothing and trained everything
}

__all__ = [
    "ConfigError",
    "OVERRIDE_USAGE",
    "load_config",
    "config_from_dict",
    "config_to_dict",
    "dump_yaml",
]


def load_config(path: str | os.PathLike, overrides: Sequence[str] | None = None, history: bool = False):
    """Load a YAML config (merged onto its ``base:`` files) and dotted overrides onto the schema.

    Args:
        path: the YAML file.
        overrides: ``["optim.lr=1e-4", "data.source.root=/data/nuscenes"]``.
        history: the file is an older run's resolved ``config.yaml``: keys retired since
            (``schema.RETIRED_KEYS``) are dropped and retired values (:data:`RETIRED_VALUES`) replaced,
            with a log line, instead of being an error.
    Returns:
        :class:`udga.config.schema.Config`.
    Raises:
        ConfigError: a missing file, a YAML syntax error (file and line), a base with a ``base:``
            of its own (naming both files), a bad override, an unknown or retired key or a wrong type.
    """
    from udga.config.schema import RETIRED_KEYS, Config  # sections import their packages; keep this lazy

    sources: dict[str, str] = {}
    tree = read_yaml_tree(path, sources)
    apply_overrides(tree, list(overrides or []), sources)
    _log_dropped(retire_keys(tree, RETIRED_KEYS, sources, history), str(path))
    _retire_values(tree, sources, history, str(path))
    return from_tree(Config, tree, sources)


def config_from_dict(tree: dict[str, Any], origin: str = "<dict>", history: bool = True):
    """Rebuild a :class:`Config` from :func:`config_to_dict` output (e.g. from a checkpoint); a stored
    config is history by default: keys retired since it was written are dropped and retired values
    replaced (and logged)."""
    from udga.config.schema import RETIRED_KEYS, Config

    tree = copy.deepcopy(tree)  # retire_keys edits (nested) sections: leave the caller's tree as it is
    sources = {key: origin for key in tree}
    _log_dropped(retire_keys(tree, RETIRED_KEYS, sources, history), origin)
    _retire_values(tree, sources, history, origin)
    return from_tree(Config, tree, sources)


def _retire_values(tree: dict[str, Any], sources: dict[str, str], history: bool, origin: str) -> None:
    """With ``history``, replace the :data:`RETIRED_VALUES` of ``tree`` by what does the same now (``tree``
    gets a new section; the old one is not edited); else raise a ConfigError naming the key, its file and
    the replacement."""
    for dotted, retired in RETIRED_VALUES.items():
        section, key = dotted.split(".")
        node = tree.get(section)
        value = node.get(key) if isinstance(node, dict) else None
        if not isinstance(value, str) or value not in retired:
            continue
        if not history:
            raise _key_error(dotted, sources, f"{value!r} is retired: use {retired[value]!r}, which does the same")
        tree[section] = {**node, key: retired[value]}
        logger.info("%s: retired value %s=%s read as %s (recorded by an older version)", origin, dotted, value, retired[value])


def _log_dropped(keys: Sequence[str], origin: str) -> None:
    if keys:
        logger.info("%s: retired config key(s) %s dropped (recorded by an older version)", origin, ", ".join(keys))


def config_to_dict(cfg: Any) -> dict[str, Any]:
    """A config as plain data (YAML/JSON safe)."""
    return to_tree(cfg)
