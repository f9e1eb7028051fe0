"""The scorer's ROS 1 bag reader (evaluation/ros1_reader.py): rosbags.rosbag1.Reader with a type store cached per
process for the same definitions. It must read every bag to the same messages, and fail on every broken bag with
the same error, as rosbags' AnyReader (the path it replaces, still used for ROS 2 bags and older rosbags), and a
cached type store must never decode a bag whose definitions differ from those it was built from."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from dra_mppi_ros.evaluation import SCORING_SCHEMA, bag_reader, ros1_reader
from dra_mppi_ros.evaluation.bag_reader import _read, _Selection, read_recording
from dra_mppi_ros.evaluation.errors import BagError
from dra_mppi_ros.evaluation.synthetic import SyntheticRun, linear_pedestrians, straight_robot, write_run_bag
from dra_mppi_ros.task import Scenario

CONFIG = SCORING_SCHEMA.defaults()
THING = "test_msgs/msg/Thing"

needs_fast_path = pytest.mark.skipif(not ros1_reader.FAST_ROS1, reason="this rosbags release reads with AnyReader")


@pytest.fixture(autouse=True)
def empty_caches(monkeypatch):
    monkeypatch.setattr(ros1_reader, "_ROS1_TYPESTORES", {})
    monkeypatch.setattr(bag_reader, "_TYPESTORES", {})


def _run_bag(path: str) -> str:
    data = {"name": "unit", "timeout": 10.0,
            "robot": {"start": [0.0, 0.0, 0.0], "goal": [8.0, 0.0], "goal_tolerance": 0.5, "radius": 0.3},
            "pedestrians": {"count": 1, "radius": 0.3, "model": "unimodal"}}
    t = 50.0 + np.arange(41) / 10.0
    positions, velocities = linear_pedestrians(t, [3], [[4.0, 1.0]], np.zeros((1, 2)))
    run = SyntheticRun(t, straight_robot(t, 1.0), np.array([3]), positions, velocities)
    return write_run_bag(path, Scenario.from_dict(data).with_run(planner="dra_mppi", seed=1), run, write_tracked=True)


def _store(msgdef: str, msgtype: str = THING) -> Any:
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(msgdef, msgtype))
    return store


def _custom_bag(path: Path, msgdef: str, values: List[Dict[str, Any]], topic: str = "/thing",
                text: Optional[str] = None, md5sum: Optional[str] = None) -> str:
    """A bag with one connection of THING defined by ``msgdef`` (its messages ``values``); ``text`` / ``md5sum``
    replace the definition text / digest the connection carries."""
    from rosbags.rosbag1 import Writer

    store = _store(msgdef)
    gen_text, gen_md5 = store.generate_msgdef(THING)
    with Writer(path) as writer:
        conn = writer.add_connection(topic, THING, msgdef=gen_text if text is None else text,
                                     md5sum=gen_md5 if md5sum is None else md5sum)
        for i, fields in enumerate(values):
            writer.write(conn, (i + 1) * 10 ** 9, bytes(store.serialize_ros1(store.types[THING](**fields), THING)))
    return str(path)


def _read_things(path: str, topic: str = "/thing") -> List[Any]:
    """The messages of ``topic`` as the scorer reads an unstamped role (deserialized with the bag's types)."""
    _, messages = _read(path, lambda available: _Selection("sim", {"thing": topic}, ("thing",), ()))
    return messages["thing"]


def _plain(x: Any) -> Any:
    """A comparable form of what a reader returns (messages of different type stores, arrays, NaN)."""
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return (type(x).__name__, tuple((f.name, _plain(getattr(x, f.name))) for f in dataclasses.fields(x)))
    if isinstance(x, np.ndarray):
        return ("ndarray", x.dtype.str, x.shape, x.tobytes())
    if isinstance(x, float):
        return ("float", x.hex())
    if isinstance(x, (list, tuple)):
        return (type(x).__name__, tuple(_plain(v) for v in x))
    if isinstance(x, dict):
        return ("dict", tuple((k, _plain(v)) for k, v in x.items()))
    if hasattr(x, "__dict__") and not isinstance(x, type):
        return (type(x).__name__, _plain(vars(x)))
    return x


def _outcome(monkeypatch, fast: bool, read, *args: Any) -> Tuple[str, Any]:
    """``read(*args)`` with the ROS 1 reader (``fast``) or AnyReader: ("ok", what it read) or (error class,
    message)."""
    monkeypatch.setattr(ros1_reader, "FAST_ROS1", fast)
    try:
        return "ok", _plain(read(*args))
    except BagError as exc:
        return type(exc).__name__, str(exc)


def test_a_ros1_bag_is_opened_without_anyreader_and_a_ros2_directory_with_it(tmp_path, monkeypatch):
    bag = _custom_bag(tmp_path / "one.bag", "float64 value", [{"value": 1.0}])
    assert isinstance(ros1_reader.open_bag(bag), ros1_reader.Ros1Bag if ros1_reader.FAST_ROS1 else AnyReader)
    opened = []
    monkeypatch.setattr(ros1_reader, "AnyReader", lambda paths: opened.append(paths) or "any reader")
    assert ros1_reader.open_bag(str(tmp_path / "ros2_bag")) == "any reader"
    assert opened == [[tmp_path / "ros2_bag"]]


@needs_fast_path
def test_the_same_definition_under_one_topic_decodes_each_bag_with_its_own_definition(tmp_path, monkeypatch):
    """Two bags, the same topic and type name, different definitions: each decoded with its own, however often
    and in whichever order they are read (a type store reused by topic or type name would decode one wrongly)."""
    first = _custom_bag(tmp_path / "first.bag", "float64 value\nstring name", [{"value": 1.5, "name": "a"}])
    second = _custom_bag(tmp_path / "second.bag", "int32 value\nint32 count", [{"value": 7, "count": 3},
                                                                                {"value": -2, "count": 9}])
    builds = []
    build = ros1_reader.build_typestore
    monkeypatch.setattr(ros1_reader, "build_typestore", lambda connections: builds.append(1) or build(connections))
    for path in (first, second, first, second, first):
        things = _read_things(path)
        if path == first:
            assert [(m.value, m.name) for m in things] == [(1.5, "a")] and not hasattr(things[0], "count")
            assert isinstance(things[0].value, float)
        else:
            assert [(m.value, m.count) for m in things] == [(7, 3), (-2, 9)] and not hasattr(things[0], "name")
            assert isinstance(things[0].value, int)
    assert len(builds) == 2  # one parse per distinct set of definitions, none for a bag read again
    assert len(ros1_reader._ROS1_TYPESTORES) == 2


@needs_fast_path
def test_the_cached_store_is_keyed_by_definition_text_and_bounded(tmp_path, monkeypatch):
    same_digest = [_custom_bag(tmp_path / "plain.bag", "float64 value", [{"value": 2.0}]),
                   _custom_bag(tmp_path / "commented.bag", "float64 value", [{"value": 3.0}],
                               text="# a comment: another text, the same MD5\nfloat64 value\n")]
    assert [m.value for p in same_digest for m in _read_things(p)] == [2.0, 3.0]
    assert len(ros1_reader._ROS1_TYPESTORES) == 2
    monkeypatch.setattr(ros1_reader, "MAX_TYPESTORES", 2)
    _read_things(_custom_bag(tmp_path / "third.bag", "uint8 value", [{"value": 4}]))
    assert len(ros1_reader._ROS1_TYPESTORES) <= 2


@needs_fast_path
def test_a_run_bag_reads_to_the_same_recording_as_with_anyreader(tmp_path, monkeypatch):
    path = _run_bag(str(tmp_path / "run.bag"))
    results = {}
    for fast in (False, True, True):  # the second fast read: from the cached store
        for mode in ("sim", "robot"):
            results.setdefault(mode, []).append(_outcome(monkeypatch, fast, read_recording, path, CONFIG, mode))
    for mode, outcomes in results.items():
        assert outcomes[0][0] == "ok", outcomes[0]
        assert outcomes[1] == outcomes[0] and outcomes[2] == outcomes[0], mode


def _broken_bags(tmp_path: Path) -> Dict[str, str]:
    from rosbags.rosbag1 import Writer

    bags = {}
    run = _run_bag(str(tmp_path / "run.bag"))
    with open(run, "rb") as stream:
        data = stream.read()
    truncated = tmp_path / "truncated.bag"
    truncated.write_bytes(data[: len(data) // 2])
    at = data.index(b"index_pos=") + len(b"index_pos=")
    unindexed = tmp_path / "unindexed.bag"
    unindexed.write_bytes(data[:at] + b"\x00" * 8 + data[at + 8:])
    garbage = tmp_path / "garbage.bag"
    garbage.write_bytes(b"#ROSBAG V2.0\n" + b"\x00\x13" * 100)
    empty = tmp_path / "empty.bag"
    empty.write_bytes(b"")
    directory = tmp_path / "directory.bag"
    directory.mkdir()
    bags.update(truncated=str(truncated), unindexed=str(unindexed), garbage=str(garbage), empty=str(empty),
                directory=str(directory))
    bags["digest_mismatch"] = _custom_bag(tmp_path / "mismatch.bag", "float64 value", [{"value": 1.0}],
                                          md5sum="0" * 32)
    bags["unparsable"] = _custom_bag(tmp_path / "unparsable.bag", "float64 value", [{"value": 1.0}],
                                     text="float64 value\nthis is ( not a definition\n")
    bags["no_definition"] = _custom_bag(tmp_path / "no_definition.bag", "float64 value", [{"value": 1.0}], text="")
    # two topics defining a nested type differently: the later connection's wins, then the first's digest fails
    nested = tmp_path / "nested.bag"
    outer = _store("test_msgs/Inner inner\n" + "=" * 80 + "\nMSG: test_msgs/Inner\nfloat64 x\n", "test_msgs/msg/Outer")
    inner = _store("int32 x\n", "test_msgs/msg/Inner")
    with Writer(nested) as writer:
        for topic, store, msgtype in (("/outer", outer, "test_msgs/msg/Outer"),
                                      ("/inner", inner, "test_msgs/msg/Inner")):
            text, md5 = store.generate_msgdef(msgtype)
            writer.add_connection(topic, msgtype, msgdef=text, md5sum=md5)
    bags["nested_conflict"] = str(nested)
    return bags


@needs_fast_path
def test_broken_bags_fail_with_the_same_error_as_with_anyreader(tmp_path, monkeypatch):
    for name, path in _broken_bags(tmp_path).items():
        for read, args in ((read_recording, (path, CONFIG, "auto")), (_read_things, (path,))):
            before = _outcome(monkeypatch, False, read, *args)
            assert before[0] != "ok", name
            assert _outcome(monkeypatch, True, read, *args) == before, name
            assert _outcome(monkeypatch, True, read, *args) == before, name  # nothing wrong was cached


def test_a_custom_definition_decodes_on_either_path(tmp_path, monkeypatch):
    path = _custom_bag(tmp_path / "custom.bag", "float64[] values\nstring label", [{"values": np.array([1.0, 2.5]),
                                                                                    "label": "x"}])
    outcomes = {_outcome(monkeypatch, fast, _read_things, path) for fast in (False, True)}
    assert len(outcomes) == 1
    monkeypatch.setattr(ros1_reader, "FAST_ROS1", True)
    (message,) = _read_things(path)
    assert message.label == "x" and np.array_equal(message.values, [1.0, 2.5])
