"""Configuration files read as data: a bounded ``yaml.SafeLoader`` (nothing is eval'ed; the file's size, its
aliases, nesting and expanded size are limited, a key may not repeat) for every YAML the package reads.

Needs PyYAML (the ``train`` extra), imported with this module.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, NoReturn

import yaml


class ConfigError(ValueError):
    """A configuration file that cannot be used; the message names the file and the key."""


MAX_CONFIG_BYTES = 256 * 1024
"""Largest configuration file read (bytes); the shipped ones are about 2 kB."""
MAX_YAML_ALIASES = 100
"""Most YAML aliases (``*name``) in a configuration; the shipped ones use none."""
MAX_YAML_VALUES = 10_000
"""Most values (scalars, lists and mappings) a configuration may hold with every alias expanded: a small file
of nested aliases (a "billion laughs") would otherwise expand to gigabytes when it is validated."""
SCALAR_CHARS = 64
"""A long string counts as one value per this many characters toward :data:`MAX_YAML_VALUES` (so aliases of
a long string are bounded too)."""
MAX_YAML_DEPTH = 50
"""Deepest nesting of lists and mappings in a configuration."""


class _YAMLTooLarge(yaml.MarkedYAMLError):
    """A YAML document beyond the limits of :class:`_BoundedLoader` (with the line it was found at)."""


class _BoundedLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses, while it composes the document (before any value is built), more than
    :data:`MAX_YAML_ALIASES` aliases, nesting deeper than :data:`MAX_YAML_DEPTH`, an alias inside what it
    refers to, a key given twice in one mapping, and more than :data:`MAX_YAML_VALUES` values with the aliases
    expanded."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._expanded: dict[int, int] = {}  # id(node): its value count with every alias expanded
        self._aliases = 0
        self._depth = 0

    def _refuse(self, problem: str, mark: Any = None) -> NoReturn:
        raise _YAMLTooLarge(problem=problem, problem_mark=mark or self.peek_event().start_mark)

    def compose_node(self, parent: Any, index: Any) -> Any:
        alias = self.check_event(yaml.AliasEvent)
        if alias:
            self._aliases += 1
            if self._aliases > MAX_YAML_ALIASES:
                self._refuse(f"more than {MAX_YAML_ALIASES} aliases (*name); write the values out")
        elif self._depth >= MAX_YAML_DEPTH:
            self._refuse(f"lists or mappings nested more than {MAX_YAML_DEPTH} deep")
        self._depth += 1
        try:
            node = super().compose_node(parent, index)
        finally:
            self._depth -= 1
        if alias:  # (the node it refers to is complete, and counted, unless the alias is inside it)
            if id(node) not in self._expanded:
                self._refuse("an alias refers to a list or mapping that holds it (a recursive structure)")
            return node
        if isinstance(node, yaml.SequenceNode):
            children = node.value
        elif isinstance(node, yaml.MappingNode):
            children = [item for pair in node.value for item in pair]
        else:
            children = []
        if isinstance(node, yaml.MappingNode):
            keys = [key.value for key, _ in node.value if isinstance(key, yaml.ScalarNode)]
            repeated = sorted({key for key in keys if keys.count(key) > 1})
            if repeated:  # (PyYAML keeps the last silently: a run would train on another value than it shows)
                self._refuse(f"the key {repeated[0]!r} is given twice in one mapping", node.start_mark)
        own = 1 + len(node.value) // SCALAR_CHARS if isinstance(node, yaml.ScalarNode) else 1
        size = own + sum(self._expanded[id(child)] for child in children)
        if size > MAX_YAML_VALUES:
            self._refuse(f"more than {MAX_YAML_VALUES} values with its aliases (*name) expanded", node.start_mark)
        self._expanded[id(node)] = size
        return node


def read_yaml(path: Path) -> Any:
    """The YAML document in ``path`` (:class:`_BoundedLoader`: safe and bounded), or :class:`ConfigError` for a
    file beyond :data:`MAX_CONFIG_BYTES`, not UTF-8, not YAML or beyond the loader's limits."""
    try:
        with path.open("rb") as stream:
            raw = stream.read(MAX_CONFIG_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot be read: {exc.strerror or exc}") from None
    if len(raw) > MAX_CONFIG_BYTES:
        raise ConfigError(f"{path}: larger than {MAX_CONFIG_BYTES // 1024} KiB; a configuration is a few kB of YAML")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start}); save it as UTF-8") from None
    loader = _BoundedLoader(text)
    loader.name = str(path)  # (for the line marks of its messages)
    try:
        return loader.get_single_data()
    except _YAMLTooLarge as exc:
        raise ConfigError(f"{path}: refused: {exc}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from None
    except ValueError as exc:  # (a scalar that cannot be converted, e.g. an integer of over 4300 digits)
        raise ConfigError(f"{path}: a value that cannot be read: {exc}") from None
    finally:
        loader.dispose()
