"""Open a run bag for :mod:`.bag_reader`: a ROS 1 bag with ``rosbags.rosbag1.Reader`` and a cached type store,
anything else with ``rosbags.highlevel.AnyReader``.

Opening a ROS 1 bag with ``AnyReader`` parses every connection's message definition (rosbags' PEG parser) and
registers the types in a fresh type store (generated dataclasses), which is about a sixth of scoring a run bag.
The bags of a campaign carry the same definitions, so :class:`Ros1Bag` keeps the type store per process, keyed by
every connection's type, MD5 digest and definition text in the bag's connection order; only a new key parses the
definitions and builds a store, exactly as ``AnyReader`` does (the same parse, the same registration order, the
same digest check), so the types still come from the bag's own definitions and a bag is still self-describing.
A broken definition or a digest that does not match its definition is the same ``AnyReaderError`` as before, and a
reader error on opening is turned into one as ``AnyReader`` turns it.

This mirrors ``AnyReader`` of the rosbags 0.11 releases from 0.11.9 on (``requirements.txt``); other releases
(Noetic's rosbags < 0.10, whose API differs) keep ``AnyReader`` for every bag (:data:`FAST_ROS1` is False).
``test/test_bag_reader_ros1.py`` checks that both open the same bags to the same messages and errors.
"""

from __future__ import annotations

from contextlib import suppress
from pathlib import Path
from typing import Any, Collection, Dict, Iterator, List, Tuple

from rosbags.highlevel import AnyReader


def _release() -> Tuple[int, ...]:
    try:
        from importlib.metadata import version

        return tuple(int(part) for part in version("rosbags").split(".")[:3])
    except Exception:  # not installed as a distribution, or a version string that is not x.y.z
        return ()


try:
    from rosbags.highlevel import AnyReaderError
    from rosbags.interfaces import MessageDefinitionFormat
    from rosbags.rosbag1 import Reader as _Reader1
    from rosbags.rosbag1 import ReaderError as _ReaderError1
    from rosbags.serde import SerdeError
    from rosbags.typesys import Stores, TypesysError, get_types_from_idl, get_types_from_msg, get_typestore

    #: Whether ROS 1 bags are opened with :class:`Ros1Bag` (the rosbags releases whose AnyReader it mirrors).
    FAST_ROS1 = (0, 11, 9) <= _release() < (0, 12)
except ImportError:  # an older rosbags: AnyReader for every bag
    FAST_ROS1 = False

#: Type stores built from ROS 1 bags' definitions, per process: key (msgtype, digest, definition format, definition
#: text) of every connection, in the bag's order. Emptied when it grows past :data:`MAX_TYPESTORES`.
_ROS1_TYPESTORES: Dict[Tuple[Tuple[Any, ...], ...], Any] = {}
MAX_TYPESTORES = 64


def open_bag(path: str) -> Any:
    """A reader for ``path`` to use as a context manager: :class:`Ros1Bag` for a ``.bag`` when :data:`FAST_ROS1`,
    else ``AnyReader([Path(path)])`` (a ROS 2 bag directory, or an older rosbags)."""
    if FAST_ROS1 and Path(path).suffix == ".bag":  # AnyReader's own test for a ROS 1 bag
        return Ros1Bag(path)
    return AnyReader([Path(path)])


def typestore_key(connections: Collection[Any]) -> Tuple[Tuple[Any, ...], ...]:
    """The cache key of a bag's connections: what the type store built from them depends on."""
    return tuple((c.msgtype, c.digest, c.msgdef.format, c.msgdef.data) for c in connections)


def build_typestore(connections: List[Any]) -> Any:
    """A type store of the connections' definitions, as ``AnyReader`` (rosbags 0.11.9) builds it when it opens a
    ROS 1 bag: each definition parsed in connection order (a later one replaces a type defined before), then
    registered in an empty store, then each type's ROS 1 MD5 checked against the digest of its last connection.
    Raises ``TypesysError`` (an unparsable definition) or ``AnyReaderError`` (no definitions, a digest
    mismatch)."""
    typs: Dict[str, Any] = {}
    digests: Dict[str, str] = {}
    if connections:
        definitions = [c for c in connections if c.msgdef.format != MessageDefinitionFormat.NONE]
        if not definitions:
            raise AnyReaderError("Bag contains no type definitions. "
                                 "Instantiate AnyReader with a default_typestore argument.")
        for connection in definitions:
            if connection.msgdef.format == MessageDefinitionFormat.MSG:
                typs.update(get_types_from_msg(connection.msgdef.data, connection.msgtype))
            else:
                assert connection.msgdef.format == MessageDefinitionFormat.IDL
                sep = "=" * 80 + "\n"
                if connection.msgdef.data.startswith(sep + "IDL: "):
                    for msgdef in connection.msgdef.data.split(sep)[1:]:
                        hdr, idl = msgdef.split("\n", 1)
                        assert hdr.startswith("IDL: ")
                        typs.update(get_types_from_idl(idl))
                else:
                    typs.update(get_types_from_idl(connection.msgdef.data))
            if connection.digest:
                digests[connection.msgtype] = connection.digest
    store = get_typestore(Stores.EMPTY)
    store.register(typs)
    for msgtype, digest in digests.items():
        have = store.generate_msgdef(msgtype)[1]
        if have != digest:
            raise AnyReaderError("Message type %r hash mismatch %s != %s" % (msgtype, have, digest))
    return store


def cached_typestore(connections: List[Any]) -> Any:
    """The type store of these connections' definitions: an earlier bag's with the same :func:`typestore_key`,
    else a new one (:func:`build_typestore`; kept only when it built without error)."""
    key = typestore_key(connections)
    store = _ROS1_TYPESTORES.get(key)
    if store is None:
        store = build_typestore(connections)
        if len(_ROS1_TYPESTORES) >= MAX_TYPESTORES:
            _ROS1_TYPESTORES.clear()
        _ROS1_TYPESTORES[key] = store
    return store


class Ros1Bag:
    """What :mod:`.bag_reader` uses of ``AnyReader`` (``is2``, ``connections``, ``topics``, ``typestore``,
    ``messages``, ``deserialize``) for one ROS 1 bag, read with ``rosbags.rosbag1.Reader`` and a type store from
    :func:`cached_typestore`. Opening raises what ``AnyReader`` raises: ``AnyReaderError`` for a reader or type
    system error, anything else as it comes."""

    is2 = False

    def __init__(self, path: str) -> None:
        self.path = Path(path)
        self._reader = _Reader1(self.path)
        self.typestore: Any = None

    def __enter__(self) -> Ros1Bag:
        try:
            self._reader.open()
            self.typestore = cached_typestore(self._reader.connections)
        except BaseException as err:
            if self._reader.bio is not None:
                with suppress(Exception):
                    self._reader.close()
            if isinstance(err, (_ReaderError1, TypesysError)):
                raise AnyReaderError(*err.args) from None
            raise
        return self

    def __exit__(self, *exc: Any) -> bool:
        self.typestore = None
        self._reader.close()
        return False

    @property
    def connections(self) -> List[Any]:
        return self._reader.connections

    @property
    def topics(self) -> Dict[str, Any]:
        """Topic name -> ``TopicInfo`` (``msgtype``, ``msgdef``, ``msgcount``, ``connections``)."""
        return self._reader.topics

    def messages(self, connections: Collection[Any] = ()) -> Iterator[Tuple[Any, int, bytes]]:
        """``(connection, time ns, raw bytes)`` of the connections' messages in bag-time order (as
        ``AnyReader.messages`` yields them from one bag)."""
        return self._reader.messages(connections=list(connections))

    def deserialize(self, rawdata: bytes, typ: str) -> Any:
        try:
            return self.typestore.deserialize_ros1(rawdata, typ)
        except SerdeError as err:
            raise AnyReaderError(*err.args) from None
