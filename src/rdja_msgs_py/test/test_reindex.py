"""``rdja-bag reindex`` on bags written here and cut as a killed writer or a damaged disk leaves them.

A killed writer leaves what it had flushed: a copy of the MCAP file taken while the writer is open is
exactly that. The expected messages of a bag cut at byte X are those of the chunks that end before X, found
with the MCAP project's own reader (its chunk indexes of the closed file), not with the code under test.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from typing import Any

import pytest
import yaml
from mcap.reader import make_reader
from rcl_interfaces.msg import Parameter, ParameterEvent, ParameterType, ParameterValue
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from rdja_msgs_py import qos
from rdja_msgs_py.bags import writing
from rdja_msgs_py.bags.parameters import encode_parameters
from rdja_msgs_py.bags.reading import BagError, custom_data, open_bag, raw_messages
from rdja_msgs_py.bags.reindex import reindex
from rdja_msgs_py.bags.summary import summarize
from rdja_msgs_py.bags.writing import BagWriter
from rdja_msgs_py.typestore import jazzy_typestore

T0 = 1_700_000_000_000_000_000    # ns
STATES = "/rdja/actuator_states"
EVENTS = "/parameter_events"
PARAMS = encode_parameters({"/impedance_controller": {"Kd": 50.0, "zeta": 0.7}}, recorded_by="test")


def _state(k: int) -> bytes:
    m = JointState()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(T0 + k * 1_000_000, 1_000_000_000)
    m.name = ["actuator1", "actuator2"]
    m.position = [0.001 * k, -0.001 * k]
    return serialize_message(m)


def _kd_event(kd: float) -> bytes:
    e = ParameterEvent()
    e.node = "/impedance_controller"
    e.changed_parameters = [Parameter(name="Kd", value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                                                      double_value=kd))]
    return serialize_message(e)


class Recording:
    """A bag being written: 5 chunks of 400 samples, a Kd change in the third; :meth:`killed` copies what a
    SIGKILL would leave, :meth:`close` closes it."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.bag = BagWriter(path, chunk_period=3600.0)        # chunks only where the test flushes
        self.bag.open()
        self.states = self.bag.add_topic(STATES, "sensor_msgs/msg/JointState", [qos.CONTROL])
        self.events = self.bag.add_topic(EVENTS, "rcl_interfaces/msg/ParameterEvent", [qos.DIAGNOSTICS])
        self.bag.keep_custom_data(PARAMS)
        self.written: list[tuple[str, int, bytes]] = []
        for chunk in range(5):
            for i in range(400):
                k = 400 * chunk + i
                self._write(STATES, self.states, T0 + k * 1_000_000 + 50_000, _state(k))
                if k == 1000:
                    self._write(EVENTS, self.events, T0 + k * 1_000_000 + 60_000, _kd_event(80.0))
            self.bag.flush()
        self.flushed = list(self.written)
        for k in range(2000, 2100):                               # in the open chunk: lost at a kill
            self._write(STATES, self.states, T0 + k * 1_000_000 + 50_000, _state(k))

    def _write(self, topic: str, conn: Any, t: int, data: bytes) -> None:
        self.bag.write(conn, t, data)
        self.written.append((topic, t, data))

    def killed(self, to: Path) -> Path:
        to.mkdir()
        shutil.copy(self.path / f"{self.path.name}.mcap", to / f"{to.name}.mcap")
        return to

    def close(self) -> Path:
        self.bag.set_custom_data(PARAMS)
        self.bag.close()
        return self.path


@pytest.fixture
def recording(tmp_path: Path) -> Recording:
    return Recording(tmp_path / "live")


def _messages(bag: Path) -> list[tuple[str, int, bytes]]:
    with open_bag(bag) as reader:
        return [(c.topic, t, d) for c, t, d in raw_messages(reader, list(reader.connections), str(bag))]


def _files(bag: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(bag.iterdir())}


def _metadata(bag: Path) -> dict[str, Any]:
    return dict(yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"])


def test_a_killed_bag_gets_back_every_flushed_message_and_its_metadata(recording: Recording, tmp_path: Path) -> None:
    bag = recording.killed(tmp_path / "killed")
    with pytest.raises(BagError, match=r"no metadata\.yaml: a recording that was never closed"):
        summarize(bag)
    report = reindex(bag)
    assert report.changed and report.metadata_written and report.message_count == 2001
    assert report.files[0].cut is None and report.files[0].chunks == 6   # (the first: the topics and parameters)
    assert sorted(_messages(bag), key=lambda m: m[1]) == sorted(recording.flushed, key=lambda m: m[1])

    meta = _metadata(bag)
    assert (meta["version"], meta["storage_identifier"], meta["ros_distro"]) == (9, "mcap", "jazzy")
    assert meta["message_count"] == 2001 and meta["relative_file_paths"] == ["killed.mcap"]
    assert meta["starting_time"]["nanoseconds_since_epoch"] == T0 + 50_000
    assert meta["duration"]["nanoseconds"] == 1999 * 1_000_000
    assert meta["files"] == [{"path": "killed.mcap", "starting_time": {"nanoseconds_since_epoch": T0 + 50_000},
                              "duration": {"nanoseconds": 1999 * 1_000_000}, "message_count": 2001}]
    topics = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    assert {n: t["message_count"] for n, t in topics.items()} == {STATES: 2000, EVENTS: 1}
    states = topics[STATES]["topic_metadata"]
    assert states["type"] == "sensor_msgs/msg/JointState" and states["serialization_format"] == "cdr"
    assert states["type_description_hash"] == jazzy_typestore().hash_rihs01("sensor_msgs/msg/JointState")
    offered = states["offered_qos_profiles"][0]
    assert (offered["reliability"], offered["durability"], offered["depth"]) == ("reliable", "volatile", 5)
    # The parameters kept in the file at the start, with the change the recorded /parameter_events announced.
    with open_bag(bag) as reader:
        custom = custom_data(reader)
    assert json.loads(custom["rdja.parameters"]) == {"/impedance_controller": {"Kd": 50.0, "zeta": 0.7}}
    assert json.loads(custom["rdja.parameter_changes"]) == [[T0 + 1000 * 1_000_000 + 60_000, "/impedance_controller",
                                                             "Kd", 80.0]]
    assert summarize(bag).parameters.changed("/impedance_controller", "Kd")[0].value == 80.0
    # The MCAP project's reader reads it, summary and all.
    with (bag / "killed.mcap").open("rb") as f:
        mcap = make_reader(f)
        stats = mcap.get_summary()
        assert stats is not None and stats.statistics is not None and stats.statistics.message_count == 2001
        assert sum(1 for _ in mcap.iter_messages()) == 2001


def test_cuts_at_any_offset_keep_the_chunks_before_them(recording: Recording, tmp_path: Path) -> None:
    closed = recording.close()
    source = (closed / "live.mcap").read_bytes()
    with (closed / "live.mcap").open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    assert len(chunks) == 7                    # the topics and parameters, 5 x 400 samples, the last 100
    ends = [c.chunk_start_offset + c.chunk_length for c in chunks]
    cuts = [chunks[1].chunk_start_offset + 5,                      # in a chunk's header
            chunks[2].chunk_start_offset + chunks[2].chunk_length // 2,  # in the middle of a chunk
            ends[3],                                               # just after a chunk (its indexes cut)
            ends[3] + 20,                                          # in its message index
            chunks[4].chunk_start_offset,                          # on a record boundary
            ends[-1] + 30,                                         # in the summary
            len(source) - 3]                                       # in the closing magic
    for i, cut in enumerate(cuts):
        bag = tmp_path / f"cut{i}"
        bag.mkdir()
        (bag / f"cut{i}.mcap").write_bytes(source[:cut])
        report = reindex(bag)
        whole = sum(1 for e in ends if e <= cut)
        states = [m for m in _messages(bag) if m[0] == STATES]
        assert len(states) == min(2100, max(0, whole - 1) * 400), (i, cut, whole, len(states))
        assert report.files[0].chunks == whole, (i, report.text())
        inside = any(c.chunk_start_offset < cut < e for c, e in zip(chunks, ends, strict=True))
        assert (report.files[0].cut is not None and report.files[0].cut.kind == "Chunk") == inside, report.text()
        if inside:
            assert "dropped a Chunk cut by the end of the file" in report.text()


def test_a_complete_bag_is_left_as_it_is_and_reindex_is_idempotent(recording: Recording, tmp_path: Path) -> None:
    killed = recording.killed(tmp_path / "killed")
    closed = recording.close()
    before = _files(closed)
    stamps = {p.name: p.stat().st_mtime_ns for p in closed.iterdir()}
    report = reindex(closed)
    assert not report.changed and "complete, nothing to do" in report.text()
    assert _files(closed) == before and {p.name: p.stat().st_mtime_ns for p in closed.iterdir()} == stamps

    reindex(killed)
    once = _files(killed)
    again = reindex(killed)
    assert not again.changed and _files(killed) == once
    assert sorted(once) == ["killed.mcap", "metadata.yaml"]      # no temporary file left


def test_a_missing_metadata_yaml_is_rebuilt_from_the_closed_file(recording: Recording) -> None:
    closed = recording.close()
    original = _metadata(closed)
    mcap = (closed / "live.mcap").read_bytes()
    (closed / "metadata.yaml").unlink()
    report = reindex(closed)
    assert report.metadata_written and not report.files[0].rewritten
    assert (closed / "live.mcap").read_bytes() == mcap
    assert _metadata(closed) == original          # (the file's own copy: custom_data and all)


def _refused(bag: Path, match: str) -> None:
    before = _files(bag) if bag.is_dir() else {bag.name: bag.read_bytes()}
    with pytest.raises(BagError, match=match):
        reindex(bag)
    assert (_files(bag) if bag.is_dir() else {bag.name: bag.read_bytes()}) == before


def test_malformed_bags_are_refused_and_nothing_changes(recording: Recording, tmp_path: Path) -> None:
    killed = recording.killed(tmp_path / "killed")
    data = (killed / "killed.mcap").read_bytes()
    with (recording.close() / "live.mcap").open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    third = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)[2]

    # Bytes missing in the middle of a chunk: the chunk runs into the records after it.
    gap = tmp_path / "gap"
    gap.mkdir()
    middle = third.chunk_start_offset + third.chunk_length // 2
    (gap / "gap.mcap").write_bytes(data[:middle] + data[middle + 100:])
    _refused(gap, r"gap.mcap: damaged at byte \d+")
    # A flipped byte in a chunk's message: its record no longer fits.
    flipped = tmp_path / "flipped"
    flipped.mkdir()
    at = third.chunk_start_offset + 9 + 40 + 3        # the length of the chunk's first record
    (flipped / "flipped.mcap").write_bytes(data[:at] + bytes([data[at] ^ 0x40]) + data[at + 1:])
    _refused(flipped, r"damaged at byte \d+ \(Chunk record\)")
    # Garbage, an empty file, a file cut inside its header, a directory without MCAP files, a missing path.
    garbage = tmp_path / "garbage"
    garbage.mkdir()
    (garbage / "garbage.mcap").write_bytes(os.urandom(4096))
    _refused(garbage, "not an MCAP file")
    (tmp_path / "empty.mcap").write_bytes(b"")
    _refused(tmp_path / "empty.mcap", "empty file")
    (tmp_path / "head.mcap").write_bytes(data[:12])
    _refused(tmp_path / "head.mcap", "nothing to salvage")
    (tmp_path / "nobag").mkdir()
    (tmp_path / "nobag" / "notes.txt").write_text("x")
    _refused(tmp_path / "nobag", "not a rosbag2 MCAP bag")
    with pytest.raises(BagError, match="no such bag"):
        reindex(tmp_path / "missing")


def test_a_bare_mcap_file_is_reindexed_in_place(recording: Recording, tmp_path: Path) -> None:
    bare = recording.killed(tmp_path / "killed") / "killed.mcap"
    report = reindex(bare)
    assert report.changed and not report.metadata_written
    assert sorted(p.name for p in bare.parent.iterdir()) == ["killed.mcap"]
    assert len(_messages(bare)) == 2001


def test_a_full_disk_leaves_whole_chunks_and_the_writer_writes_nothing_more(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    bag = BagWriter(tmp_path / "full", chunk_period=3600.0)
    bag.open()
    conn = bag.add_topic(STATES, "sensor_msgs/msg/JointState")
    for k in range(300):
        bag.write(conn, T0 + k, _state(k))
    bag.flush()
    mcap = tmp_path / "full" / "full.mcap"
    room = mcap.stat().st_size + 5000          # the disk fills inside the next chunk
    real_write = os.write

    def full(fd: int, data: Any) -> int:
        left = room - os.fstat(fd).st_size
        if left <= 0:
            raise OSError(28, "No space left on device")
        return real_write(fd, bytes(data)[:left])

    monkeypatch.setattr(writing.os, "write", full)
    for k in range(300, 600):
        bag.write(conn, T0 + k, _state(k))
    with pytest.raises(BagError, match="No space left on device"):
        bag.flush()
    assert isinstance(bag.error, OSError) and mcap.stat().st_size == room
    with pytest.raises(BagError, match="failed earlier"):
        bag.write(conn, T0 + 600, _state(600))
    room += 10**6                                # room again: still nothing more is written
    with pytest.raises(BagError, match=r"not closed: writing the bag failed earlier: .*No space left"):
        bag.close()
    monkeypatch.undo()
    assert mcap.stat().st_size == room - 10**6 and not (tmp_path / "full" / "metadata.yaml").exists()
    report = reindex(tmp_path / "full")
    assert report.files[0].cut is not None and report.files[0].cut.kind == "Chunk"
    assert [t for _, t, _ in _messages(tmp_path / "full")] == [T0 + k for k in range(300)]


def test_the_open_chunk_goes_to_the_file_within_the_chunk_period(tmp_path: Path, monkeypatch: pytest.MonkeyPatch
                                                                  ) -> None:
    now = [1000.0]
    monkeypatch.setattr(writing.time, "monotonic", lambda: now[0])
    bag = BagWriter(tmp_path / "timed", chunk_period=0.1)
    bag.open()
    conn = bag.add_topic(STATES, "sensor_msgs/msg/JointState")
    mcap = tmp_path / "timed" / "timed.mcap"
    for k in range(1000):                          # 1 kHz for 1 s
        now[0] = 1000.0 + k * 1e-3
        bag.write(conn, T0 + k * 1_000_000, _state(k))
        if k % 50 == 49:                           # what a SIGKILL would leave now
            copy = tmp_path / f"at{k}"
            copy.mkdir()
            shutil.copy(mcap, copy / f"at{k}.mcap")
            reindex(copy)
            kept = [t for _, t, _ in _messages(copy)]
            assert kept == [T0 + j * 1_000_000 for j in range(len(kept))]
            assert k - len(kept) < 100, (k, len(kept))    # nothing older than the chunk period is lost
    now[0] += 0.1                                  # no more messages: a periodic flush_due writes the rest
    bag.flush_due()
    copy = tmp_path / "idle"
    copy.mkdir()
    shutil.copy(mcap, copy / "idle.mcap")
    reindex(copy)
    assert len(_messages(copy)) == 1000


def test_an_error_while_closing_is_kept_the_file_closed_and_what_was_flushed_salvaged(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    bag = BagWriter(tmp_path / "closing", chunk_period=3600.0)
    bag.open()
    queued = writing.QueuedWriter(bag, period=60.0)
    conn = queued.add_topic(STATES, "sensor_msgs/msg/JointState")
    for k in range(300):
        queued.write(conn, T0 + k, _state(k))
    queued._drain()                           # (what the thread does every period)
    bag.flush()
    for k in range(300, 400):
        queued.write(conn, T0 + k, _state(k))
    fds = len(os.listdir("/proc/self/fd"))

    def full(fd: int, data: Any) -> int:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(writing.os, "write", full)
    with pytest.raises(BagError, match=r"closing the bag failed: \[Errno 28\] No space left on device"):
        queued.close()
    monkeypatch.undo()
    assert isinstance(queued.error, OSError) and bag.error is queued.error
    assert len(os.listdir("/proc/self/fd")) == fds - 1          # the bag's file is closed
    assert not (tmp_path / "closing" / "metadata.yaml").exists()
    reindex(tmp_path / "closing")
    assert [t for _, t, _ in _messages(tmp_path / "closing")] == [T0 + k for k in range(300)]
