"""The project's YAML loader: safe loading that rejects duplicate mapping keys.

PyYAML keeps the last of two equal keys in a mapping without a word, so a file with ``timeout: 60``
and, further down, ``timeout: 0`` silently means 0. Every configuration and scenario file, and the
scenario YAML of ``/scenario``, is read through :func:`parse_yaml`, which raises a
:class:`~dra_mppi_ros.configuration.schema.ConfigError` naming the file, the key (as a dotted path,
``pedestrians.count``) and the line of both occurrences.
"""

from __future__ import annotations

from typing import IO, Any, Dict, List, Set, Tuple, Union

import yaml

from dra_mppi_ros.configuration.errors import ConfigError

_BASE_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # libyaml when present
_MERGE_TAG = "tag:yaml.org,2002:merge"


class _Loader(_BASE_LOADER):  # type: ignore[misc, valid-type]
    """The safe loader; a separate class so that nothing registered on it leaks into PyYAML's own."""


def _prefix(source: str) -> str:
    return (source + ": ") if source else ""


def _key_name(path: str, key: Any) -> str:
    return "%s.%s" % (path, key) if path else str(key)


def _where(at: Tuple[int, int], with_column: bool) -> str:
    return ("line %d, column %d" % at) if with_column else ("line %d" % at[0])


def _check_duplicates(loader: Any, root: yaml.Node, source: str) -> None:
    """Raise ConfigError at the first mapping (document order) holding a key twice."""
    seen: Set[int] = set()
    stack: List[Tuple[yaml.Node, str]] = [(root, "")]
    while stack:
        node, path = stack.pop()
        if id(node) in seen:  # an alias of a node already checked (or a recursive structure)
            continue
        seen.add(id(node))
        children: List[Tuple[yaml.Node, str]] = []
        if isinstance(node, yaml.MappingNode):
            first_at: Dict[Any, Tuple[int, int]] = {}
            for key_node, value_node in node.value:
                if key_node.tag == _MERGE_TAG:  # '<<: *base' merges keys that explicit keys may override
                    children.append((value_node, path))
                    continue
                if isinstance(key_node, yaml.ScalarNode):
                    key = loader.construct_object(key_node)
                    at = (key_node.start_mark.line + 1, key_node.start_mark.column + 1)
                    try:
                        earlier = first_at.get(key)
                    except TypeError:  # an unhashable key: the constructor reports it
                        earlier = None
                    if earlier is not None:
                        raise ConfigError(
                            "%s%s: duplicate key '%s' (first at %s); each key may appear once"
                            % (_prefix(source), _where(at, earlier[0] == at[0]), _key_name(path, key),
                               _where(earlier, earlier[0] == at[0]))
                        )
                    try:
                        first_at[key] = at
                    except TypeError:
                        pass
                    children.append((value_node, _key_name(path, key)))
                else:
                    children.append((value_node, path))
        elif isinstance(node, yaml.SequenceNode):
            children.extend((item, "%s[%d]" % (path, i)) for i, item in enumerate(node.value))
        stack.extend(reversed(children))


def parse_yaml(stream: Union[str, bytes, IO[Any]], source: str = "") -> Any:
    """Load one YAML document safely (None when empty); duplicate keys and syntax errors raise
    :class:`ConfigError` prefixed with ``source`` (a file name or a topic)."""
    loader = _Loader(stream)
    try:
        root = loader.get_single_node()
        if root is None:
            return None
        _check_duplicates(loader, root, source)
        return loader.construct_document(root)
    except yaml.YAMLError as exc:
        raise ConfigError("%sinvalid YAML: %s" % (_prefix(source), exc)) from None
    finally:
        loader.dispose()


def parse_yaml_mapping(stream: Union[str, bytes, IO[Any]], source: str = "") -> Dict[str, Any]:
    """:func:`parse_yaml` for a document that must be a mapping (an empty document gives ``{}``)."""
    data = parse_yaml(stream, source)
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError("%sexpected a mapping at the top level, got %s" % (_prefix(source), type(data).__name__))
    return data
