"""Typed, strict YAML configuration onto any dataclass schema (standard library, PyYAML, hydra-core).

This layer knows no experiment: the root schema and the keys and values retired from it
belong to the layer that consumes the whole config (``udga.engine.schema``: its
``load_config(path, overrides)`` is :func:`load` bound to the root ``Config``). Configs are
YAML files that may name their bases with ``base:`` (one file or a list of files, none of
which has a ``base:`` of its own: inheritance is one level deep), with dotted overrides from
the command line. Unknown keys and wrongly typed values are errors that name the key, the
file it came from and the closest valid keys.
"""

from __future__ import annotations

import copy
import logging
import os
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence, TypeVar

from udga.config.loader import (
    OVERRIDE_USAGE,
    ConfigError,
    apply_overrides,
    dump_yaml,
    from_tree,
    read_yaml_tree,
    retire_keys,
    retire_values,
    to_tree,
)

__all__ = [
    "ConfigError",
    "OVERRIDE_USAGE",
    "Retired",
    "load",
    "from_dict",
    "config_to_dict",
    "dump_yaml",
]

logger = logging.getLogger(__name__)  # stdlib: config sits below udga.utils

T = TypeVar("T")


@dataclass(frozen=True)
class Retired:
    """What a schema no longer has: an error in a config a user writes, dropped or replaced (and logged)
    in the stored config of an older run (``history=True``)."""

    keys: Mapping[str, str] = field(default_factory=dict)  # dotted key -> what replaces it
    values: Mapping[str, Mapping[str, str]] = field(default_factory=dict)  # dotted key -> {old value: value that does the same}


def load(schema: type[T], path: str | os.PathLike, overrides: Sequence[str] | None = None, *,
         history: bool = False, retired: Retired = Retired()) -> T:
    """Load a YAML config (merged onto its ``base:`` files) and dotted overrides onto ``schema``.

    Args:
        schema: the root dataclass.
        path: the YAML file.
        overrides: ``["optim.lr=1e-4", "data.source.root=/data/nuscenes"]``.
        history: the file is an older run's resolved ``config.yaml``: ``retired`` keys are dropped
            and ``retired`` values replaced, with a log line, instead of being an error.
        retired: the keys and values ``schema`` no longer has.
    Raises:
        ConfigError: a missing file, a YAML syntax error (file and line), a base with a ``base:``
            of its own (naming both files), a bad override, an unknown or retired key or a wrong type.
    """
    sources: dict[str, str] = {}
    tree = read_yaml_tree(path, sources)
    apply_overrides(tree, list(overrides or []), sources)
    return _build(schema, tree, sources, history, retired, str(path))


def from_dict(schema: type[T], tree: dict[str, Any], origin: str = "<dict>", *, history: bool = True,
              retired: Retired = Retired()) -> T:
    """Rebuild ``schema`` from :func:`config_to_dict` output (e.g. from a checkpoint); a stored config is
    history by default: ``retired`` keys are dropped and ``retired`` values replaced (and logged)."""
    tree = copy.deepcopy(tree)  # retire_keys edits (nested) sections: leave the caller's tree as it is
    return _build(schema, tree, {key: origin for key in tree}, history, retired, origin)


def config_to_dict(cfg: Any) -> dict[str, Any]:
    """A config as plain data (YAML/JSON safe)."""
    return to_tree(cfg)


def _build(schema: type[T], tree: dict[str, Any], sources: dict[str, str], history: bool, retired: Retired,
           origin: str) -> T:
    dropped = retire_keys(tree, retired.keys, sources, history)
    if dropped:
        logger.info("%s: retired config key(s) %s dropped (recorded by an older version)", origin, ", ".join(dropped))
    replaced = retire_values(tree, retired.values, sources, history)
    if replaced:
        logger.info("%s: retired value(s) %s (recorded by an older version)", origin, ", ".join(replaced))
    return from_tree(schema, tree, sources)
