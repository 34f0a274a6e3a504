"""Bags: rosbag2 recordings (MCAP or sqlite3) of a run, written and read without ROS.

Uses the ``rosbags`` library (pure Python) with the ROS 2 Jazzy type store, so a bag written
here plays in ``ros2 bag`` on a full ROS install and a bag recorded there reads back here.

What a run's bag holds (docs/INTERFACES.md, sdfc.runlog):
  - every RunLog stream on its bus topic (``runlog.TOPIC_OF``), stamped t = tick * 1 ms: driver
    state, dynamics and ground truth as the typed ``sdfc_msgs/msg/DriverState``, ``Dynamics``,
    ``GroundTruth`` (what the graph publishes; :mod:`sdfc.bus_messages`), sensor frames and
    setpoints as ``std_msgs/msg/Float64MultiArray`` with a labelled ``MultiArrayLayout``
    (``sdfc.bus.layout_dims``). Bags written before the typed messages hold all streams as
    labelled arrays; both read back alike;
  - ``/clock`` (``rosgraph_msgs/msg/Clock``) once per recorded tick;
  - the experiment's events as ``std_msgs/msg/String`` JSON on ``runlog.TOPIC_EVENTS``;
  - the run's meta (a dict) as one latched ``std_msgs/msg/String`` JSON on ``TOPIC_META``
    (transient-local QoS on the connection, so a player re-offers it to late subscribers).

A bag whose writer was killed (no MCAP summary/footer, or an un-closed sqlite3 database) is
read as far as it goes: :func:`read_runlog` then flags ``meta["truncated"] = True`` with the
number of ticks recovered, or raises :class:`sdfc.errors.BagError` naming the file and what is
wrong when nothing can be recovered. Timestamps are integers in [ns].
"""
from __future__ import annotations

import functools
import heapq
import json
import math
import shutil
import sqlite3
import struct
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
from rosbags.interfaces import Nodetype, Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import (CompressionFormat, CompressionMode, Reader, ReaderError, StoragePlugin, Writer,
                             WriterError)
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from sdfc import bus, bus_messages, runlog
from sdfc.errors import BagError, FrameError
from sdfc.runlog import RunLog

TOPIC_CLOCK = "/clock"
TOPIC_META = "/sdfc/experiment/meta"
TOPIC_EVENTS = runlog.TOPIC_EVENTS
T_ARRAY = "std_msgs/msg/Float64MultiArray"
T_STRING = "std_msgs/msg/String"
T_CLOCK = "rosgraph_msgs/msg/Clock"
NS_PER_TICK = 1_000_000  # one tick = 1 ms
STORAGES = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
LATCHED_TOPICS = frozenset({TOPIC_META, "/robot_description"})

# bus topic -> array kind of sdfc.bus (for the layout labels)
KIND_OF_TOPIC = {
    bus.TOPIC_SENSOR_FRAMES: "sensor_frames",
    bus.TOPIC_DUTY: "duty",
    bus.TOPIC_SETPOINTS: "setpoints",
    bus.TOPIC_DYNAMICS: "dynamics",
    bus.TOPIC_DRIVER_STATE: "driver_state",
    bus.TOPIC_GROUND_TRUTH: "ground_truth",
    bus.TOPIC_FEEDFORWARD: "feedforward",
}
STREAM_OF_TOPIC = {topic: stream for stream, topic in runlog.TOPIC_OF.items()}
_RECORD_WIDTH = {"sensor_frames": len(bus.SENSOR_FIELDS), "duty": len(bus.DUTY_FIELDS),
                 "setpoints": len(bus.SETPOINT_FIELDS), "driver_state": len(bus.DRIVER_STATE_FIELDS),
                 "ground_truth": len(bus.TRUTH_FIELDS), "feedforward": len(bus.FEEDFORWARD_FIELDS)}

# what ROS 2 uses for a latched topic (rclpy: QoSProfile(depth=1, durability=TRANSIENT_LOCAL))
QOS_LATCHED = Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL,
                  QosTime(0, 0), QosTime(0, 0), QosLiveliness.AUTOMATIC, QosTime(0, 0), False)


def _sdfc_msgs_dir() -> Path | None:
    """interfaces/sdfc_msgs/msg of this checkout, else the installed share/sdfc_msgs/msg."""
    for d in (Path(__file__).resolve().parents[2] / "interfaces" / "sdfc_msgs" / "msg",
              Path(sys.prefix) / "share" / "sdfc_msgs" / "msg"):
        if d.is_dir():
            return d
    return None


@functools.cache
def typestore():
    """The ROS 2 Jazzy message type store with the project's sdfc_msgs (loaded once)."""
    store = get_typestore(Stores.ROS2_JAZZY)
    d = _sdfc_msgs_dir()
    if d is not None:
        types = {}
        for f in sorted(d.glob("*.msg")):
            types.update(get_types_from_msg(f.read_text(), f"sdfc_msgs/msg/{f.stem}"))
        store.register(types)
    return store


def tick_ns(tick) -> int:
    """Bag timestamp [ns] of a tick (tick * 1 ms)."""
    return int(tick) * NS_PER_TICK


def _json_default(obj):
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (set, tuple)):
        return list(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON-serialisable")


def to_json(obj) -> str:
    """JSON text of a meta dict / event list (numpy scalars and arrays become plain numbers)."""
    return json.dumps(obj, default=_json_default)


# --- message construction ------------------------------------------------------------------
def array_msg(data, topic: str | None = None):
    """Float64MultiArray of a bus array ``[tick, records...]``, labelled after ``topic``'s kind.

    Unknown topics get an unlabelled layout (no dims, data_offset 0)."""
    ts = typestore()
    dim_t = ts.types["std_msgs/msg/MultiArrayDimension"]
    layout_t = ts.types["std_msgs/msg/MultiArrayLayout"]
    values = np.ascontiguousarray(data, dtype=np.float64)
    kind = KIND_OF_TOPIC.get(topic)
    if kind is None:
        layout = layout_t(dim=[], data_offset=0)
    else:
        n_records = bus.N_JOINTS if kind == "dynamics" else (values.size - 1) // _RECORD_WIDTH[kind]
        layout = layout_t(dim=[dim_t(label=lab, size=size, stride=stride)
                               for lab, size, stride in bus.layout_dims(kind, n_records)], data_offset=1)
    return ts.types[T_ARRAY](layout=layout, data=values)


_DTYPE_OF_FIELD = {"joint_index": np.uint8, "status": np.uint32, "m_k": np.int32, "g_k": np.int32}


def typed_msg(data, kind: str):
    """The type store's sdfc_msgs message of bus array ``data`` of ``kind`` (driver_state,
    dynamics, ground_truth), its header stamped tick * 1 ms."""
    ts = typestore()
    fields = bus_messages.fields_of_array(kind, [float(v) for v in data])
    sec, nanosec = bus_messages.stamp_of_tick(fields["tick"])
    header = ts.types["std_msgs/msg/Header"](stamp=ts.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec),
                                             frame_id="")
    values = {k: (v if k in ("tick", "name") else np.asarray(v, dtype=_DTYPE_OF_FIELD.get(k, np.float64)))
              for k, v in fields.items()}
    return ts.types[bus_messages.TYPE_OF_KIND[kind]](header=header, **values)


def string_msg(text: str):
    return typestore().types[T_STRING](data=str(text))


def clock_msg(t_ns: int):
    ts = typestore()
    sec, nanosec = divmod(int(t_ns), 1_000_000_000)
    return ts.types[T_CLOCK](clock=ts.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec))


_NUMPY_OF_BASE = {"bool": np.bool_, "byte": np.uint8, "char": np.uint8, "octet": np.uint8}


def to_store_msg(obj, msgtype: str):
    """Copy a ROS-like message (rclpy message, or any object with the same attribute names) into
    the type store's class for ``msgtype``, field by field."""
    ts = typestore()
    if getattr(obj, "__msgtype__", None) == msgtype:
        return obj
    if msgtype not in ts.fielddefs:
        raise BagError(f"message type {msgtype!r} is not in the ROS 2 Jazzy type store")
    _, fields = ts.fielddefs[msgtype]
    values = {}
    for name, (node, spec) in fields:
        if not hasattr(obj, name):
            raise BagError(f"{type(obj).__name__} has no field {name!r} of {msgtype}")
        values[name] = _field_value(getattr(obj, name), node, spec)
    return ts.types[msgtype](**values)


def _field_value(value, node, spec):
    if node == Nodetype.BASE:
        return str(value) if spec[0] == "string" else value
    if node == Nodetype.NAME:
        return to_store_msg(value, spec)
    (sub_node, sub_spec), _count = spec
    if sub_node == Nodetype.BASE:
        base = sub_spec[0]
        if base == "string":
            return [str(v) for v in value]
        dtype = _NUMPY_OF_BASE.get(base, base)
        if isinstance(value, (bytes, bytearray)):
            return np.frombuffer(value, dtype=np.uint8).astype(dtype)
        return np.asarray(value, dtype=dtype)
    return [to_store_msg(v, sub_spec) for v in value]


def serialize(topic: str, msgtype: str, msg) -> bytes:
    """CDR bytes of ``msg``: raw CDR (bytes/memoryview) passes through; a list/array on an
    array topic becomes a labelled Float64MultiArray; a str on a String topic becomes String;
    a type-store or ROS-like message is converted field by field."""
    if isinstance(msg, (bytes, bytearray, memoryview)):
        return bytes(msg)
    if msgtype == T_ARRAY and isinstance(msg, (list, tuple, np.ndarray)):
        msg = array_msg(msg, topic)
    elif msgtype in bus_messages.KIND_OF_TYPE and isinstance(msg, (list, tuple, np.ndarray)):
        msg = typed_msg(msg, bus_messages.KIND_OF_TYPE[msgtype])
    elif msgtype == T_STRING and isinstance(msg, str):
        msg = string_msg(msg)
    else:
        msg = to_store_msg(msg, msgtype)
    return bytes(typestore().serialize_cdr(msg, msgtype))


def _storage_plugin(storage: str):
    if storage not in STORAGES:
        raise BagError(f"storage {storage!r} unknown: use one of {sorted(STORAGES)}")
    return STORAGES[storage]


# --- writing --------------------------------------------------------------------------------
class BagRecorder:
    """Streaming rosbag2 writer: one connection per topic, added on first write.

    ``flush_interval_s`` (wall time) bounds what a killed writer loses: every interval the
    pending MCAP chunk is written out (sqlite3: the transaction is committed), so a bag cut
    short still holds everything up to the last flush. ``None`` flushes only at close.
    ``compression="zstd"`` compresses MCAP chunks (rosbag2's storage compression).
    """

    def __init__(self, path, storage: str = "mcap", flush_interval_s: float | None = 1.0,
                 compression: str = "none"):
        self.path = Path(path)
        self.storage = storage
        self._plugin = _storage_plugin(storage)
        if compression not in ("none", "zstd") or (compression == "zstd" and storage != "mcap"):
            raise BagError(f"{self.path}: compression {compression!r} with {storage}: use 'none', "
                           "or 'zstd' with mcap")
        self.compression = compression
        if self.path.exists():
            raise BagError(f"{self.path}: exists already; a bag is never overwritten, choose a new path")
        self.flush_interval_s = flush_interval_s
        self._writer: Writer | None = None
        self._connections: dict[str, object] = {}
        self.counts: dict[str, int] = {}
        self._last_flush = time.monotonic()

    def open(self) -> "BagRecorder":
        if self._writer is not None:
            raise BagError(f"{self.path}: recorder already open")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            writer = Writer(self.path, version=9, storage_plugin=self._plugin)
            if self.compression == "zstd":
                writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
            writer.open()
        except WriterError as exc:
            raise BagError(f"{self.path}: cannot create bag: {exc}") from exc
        self._writer = writer
        self._last_flush = time.monotonic()
        return self

    @property
    def is_open(self) -> bool:
        return self._writer is not None

    def add_topic(self, topic: str, msgtype: str, latched: bool | None = None) -> None:
        """Register ``topic``; ``latched`` (default: topic in LATCHED_TOPICS) records
        transient-local QoS on the connection."""
        if self._writer is None:
            raise BagError(f"{self.path}: recorder is not open")
        if topic in self._connections:
            return
        if latched is None:
            latched = topic in LATCHED_TOPICS
        if msgtype not in typestore().fielddefs:
            raise BagError(f"{self.path}: topic {topic}: type {msgtype!r} is not a ROS 2 Jazzy message type")
        self._connections[topic] = self._writer.add_connection(
            topic, msgtype, typestore=typestore(), offered_qos_profiles=[QOS_LATCHED] if latched else [])
        self.counts[topic] = 0

    def write(self, topic: str, msgtype: str, t_ns: int, msg, latched: bool | None = None) -> None:
        """Write one message at time ``t_ns`` [ns]; ``msg`` as :func:`serialize` takes it."""
        if self._writer is None:
            raise BagError(f"{self.path}: recorder is not open")
        t_ns = int(t_ns)
        if t_ns < 0:
            raise BagError(f"{self.path}: topic {topic}: negative timestamp {t_ns} ns")
        self.add_topic(topic, msgtype, latched)
        conn = self._connections[topic]
        if conn.msgtype != msgtype:
            raise BagError(f"{self.path}: topic {topic} is {conn.msgtype}, got a {msgtype} message")
        self._writer.write(conn, t_ns, serialize(topic, msgtype, msg))
        self.counts[topic] += 1
        if self.flush_interval_s is not None and time.monotonic() - self._last_flush >= self.flush_interval_s:
            self.flush()

    def flush(self) -> None:
        """Put everything written so far into the file (see class doc)."""
        if self._writer is None:
            return
        # rosbags 0.11.9 storage writers: McapWriter keeps a pending chunk in memory
        # (close_chunk() writes it), Sqlite3Writer keeps one open transaction (conn).
        storage = self._writer.storage
        chunk = getattr(storage, "chunk", None)
        if chunk is not None and chunk.msgs and hasattr(storage, "close_chunk"):
            storage.close_chunk()
            storage.bio.flush()
        conn = getattr(storage, "conn", None)
        if conn is not None:
            conn.commit()
        self._last_flush = time.monotonic()

    def close(self) -> None:
        """Close the bag (writes MCAP summary / sqlite3 metadata and metadata.yaml)."""
        if self._writer is not None:
            writer, self._writer = self._writer, None
            writer.close()

    def __enter__(self) -> "BagRecorder":
        return self.open() if self._writer is None else self

    def __exit__(self, *exc) -> bool:
        self.close()
        return False


def write_runlog(path, log: RunLog, storage: str = "mcap", compression: str = "none") -> Path:
    """Write a RunLog as a bag at ``path`` (a new directory); returns the path.

    Messages go in timestamp order: per tick ``/clock``, then the streams in
    ``runlog.STREAMS`` order, then that tick's events; the meta first of all, latched.
    """
    path = Path(path)
    if path.exists():
        raise BagError(f"{path}: exists already; a bag is never overwritten, choose a new path")
    _storage_plugin(storage)
    arrays = {s: log.array(s) for s in runlog.STREAMS if log.array(s).size}
    if not arrays:
        raise BagError(f"{path}: the run log has no recorded ticks in any stream {runlog.STREAMS}")
    for i, ev in enumerate(log.events):
        if "tick" not in ev:
            raise BagError(f"{path}: event {i} ({ev!r}) has no 'tick'")
    for what, obj in (("meta", log.meta), ("events", log.events)):
        try:
            to_json(obj)
        except (TypeError, ValueError) as exc:
            raise BagError(f"{path}: the run log's {what} is not JSON-serialisable: {exc}") from exc
    ticks = np.unique(np.concatenate([a[:, 0] for a in arrays.values()])).astype(np.int64)

    def clock_rows():
        for k in ticks:
            yield int(k), 0, TOPIC_CLOCK, T_CLOCK, clock_msg(tick_ns(k))

    def stream_rows(order, stream, a):
        topic = runlog.TOPIC_OF[stream]
        msgtype = bus_messages.TYPE_OF_TOPIC.get(topic, T_ARRAY)
        for row in a:
            yield int(row[0]), order, topic, msgtype, row

    def event_rows():
        for i, ev in sorted(enumerate(log.events), key=lambda p: (p[1]["tick"], p[0])):
            yield int(ev["tick"]), 9, TOPIC_EVENTS, T_STRING, to_json(ev)

    sources = [clock_rows(), event_rows()]
    sources += [stream_rows(1 + runlog.STREAMS.index(s), s, a) for s, a in arrays.items()]
    first_tick = min(int(ticks[0]), min((int(ev["tick"]) for ev in log.events), default=int(ticks[0])))
    with BagRecorder(path, storage, flush_interval_s=None, compression=compression) as rec:
        rec.write(TOPIC_META, T_STRING, tick_ns(max(first_tick, 0)), to_json(log.meta), latched=True)
        for tick, _order, topic, msgtype, msg in heapq.merge(*sources, key=lambda r: (r[0], r[1])):
            rec.write(topic, msgtype, tick_ns(tick), msg)
    return path


# --- reading --------------------------------------------------------------------------------
@dataclass
class TopicInfo:
    msgtype: str
    count: int = 0
    latched: bool = False


@dataclass
class _Source:
    """One opened bag: its storage file, topics, and a way to iterate (topic, type, t_ns, cdr)."""

    file: Path
    storage: str
    topics: dict[str, TopicInfo]
    start_ns: int | None
    end_ns: int | None
    messages: Callable[[], Iterator[tuple[str, str, int, bytes]]]
    truncated: str | None = None  # why the bag is incomplete, None if it is whole
    extra: dict = field(default_factory=dict)


def _storage_file(path: Path) -> Path:
    if path.is_file():
        if path.suffix not in (".mcap", ".db3"):
            raise BagError(f"{path}: not a bag storage file (expected .mcap or .db3)")
        return path
    files = sorted(path.glob("*.mcap")) + sorted(path.glob("*.db3"))
    if not files:
        raise BagError(f"{path}: no .mcap or .db3 storage file in this directory")
    if len(files) > 1:
        raise BagError(f"{path}: several storage files {[f.name for f in files]}; split bags are not supported")
    return files[0]


def _open_source(path) -> _Source:
    path = Path(path)
    if not path.exists():
        raise BagError(f"{path}: no such bag")
    file = _storage_file(path)
    if file.suffix == ".db3":
        closed, why = _db3_closed(file)
        if not closed:
            return _recover_db3(file, why)
    if path.is_dir() and not (path / "metadata.yaml").is_file():
        target = file  # rosbags reads a bare storage file without metadata.yaml
    else:
        target = path
    try:
        reader = Reader(target)
        reader.open()
    except Exception as exc:  # noqa: BLE001 - rosbags also asserts on malformed files; all mean "unreadable"
        if file.suffix == ".mcap":
            return _recover_mcap(file, f"rosbags cannot open it ({exc})")
        raise BagError(f"{file}: unreadable sqlite3 bag: {exc}") from exc
    try:
        topics: dict[str, TopicInfo] = {}
        for c in reader.connections:
            info = topics.setdefault(c.topic, TopicInfo(c.msgtype))
            info.count += c.msgcount
            qos = getattr(c.ext, "offered_qos_profiles", []) or []
            info.latched |= any(q.durability == QosDurability.TRANSIENT_LOCAL for q in qos)
        count = reader.message_count
        start = reader.start_time if count else None
        end = reader.end_time if count else None
    finally:
        reader.close()
    storage = "mcap" if file.suffix == ".mcap" else "sqlite3"

    def messages():
        with Reader(target) as r:
            try:
                for conn, t_ns, raw in r.messages():
                    yield conn.topic, conn.msgtype, t_ns, bytes(raw)
            except (ReaderError, struct.error, AssertionError, ValueError) as exc:
                raise BagError(f"{file}: corrupt data while reading messages: {exc!r}") from exc

    # rosbags reports end_time as the last timestamp + 1 ns; keep "last message" semantics
    last = None if end is None else end - 1
    return _Source(file, storage, topics, start, last, messages)


def _latched_from_qos_text(text: str) -> bool:
    try:
        profiles = yaml.safe_load(text) or []
    except yaml.YAMLError:
        return False
    return any(isinstance(p, dict) and str(p.get("durability")).lower() in ("transient_local", "1")
               for p in profiles)


def _source_from_list(file, storage, topics, msgs, why, extra=None) -> _Source:
    msgs.sort(key=lambda m: m[2])  # stable: write order within one timestamp
    for topic, _t, _ts, _raw in msgs:
        topics[topic].count += 1
    start = msgs[0][2] if msgs else None
    end = msgs[-1][2] if msgs else None
    return _Source(file, storage, topics, start, end, lambda: iter(msgs), truncated=why, extra=extra or {})


# MCAP records (https://mcap.dev/spec): opcode u8, length u64, body.
_MCAP_MAGIC = b"\x89MCAP0\r\n"
_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK, _OP_DATA_END = 0x03, 0x04, 0x05, 0x06, 0x0F


def _mcap_str(buf, off: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", buf, off)
    if off + 4 + n > len(buf):
        raise ValueError(f"string of {n} bytes runs past its record")
    return bytes(buf[off + 4:off + 4 + n]).decode(), off + 4 + n


def _decompress(data: bytes, compression: str, size: int) -> bytes:
    if compression == "":
        return data
    if compression == "zstd":
        from backports import zstd  # rosbags' own dependency
        return zstd.decompress(data)
    if compression == "lz4":
        from lz4.frame import decompress
        return decompress(data)
    raise ValueError(f"unsupported chunk compression {compression!r}")


def _recover_mcap(file: Path, why: str) -> _Source:
    """Read an MCAP file record by record up to the first incomplete one (no index needed)."""
    data = file.read_bytes()
    if len(data) == 0:
        raise BagError(f"{file}: empty file (the writer died before writing anything)")
    if data[:8] != _MCAP_MAGIC:
        raise BagError(f"{file}: not an MCAP file (bad magic bytes)")
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str]] = {}
    topics: dict[str, TopicInfo] = {}
    msgs: list[tuple[str, str, int, bytes]] = []
    problem = None
    dropped = 0

    def records(buf, pos, where):
        """Yield (opcode, body, start) of complete records; set problem at the first cut one."""
        nonlocal problem
        while pos < len(buf):
            if len(buf) - pos < 9:
                problem = f"{where}: record header at byte {pos} cut short"
                return
            op = buf[pos]
            (n,) = struct.unpack_from("<Q", buf, pos + 1)
            end = pos + 9 + n
            if end > len(buf):
                problem = f"{where}: record 0x{op:02x} at byte {pos} cut short ({len(buf) - pos - 9} of {n} bytes)"
                return
            yield op, memoryview(buf)[pos + 9:end], pos
            pos = end

    def handle(op, body):
        nonlocal dropped
        if op == _OP_SCHEMA:
            (sid,) = struct.unpack_from("<H", body, 0)
            name, _ = _mcap_str(body, 2)
            schemas[sid] = name
        elif op == _OP_CHANNEL:
            cid, sid = struct.unpack_from("<HH", body, 0)
            topic, off = _mcap_str(body, 4)
            _encoding, off = _mcap_str(body, off)
            (mlen,) = struct.unpack_from("<I", body, off)
            off += 4
            meta, mend = {}, off + mlen
            while off < mend:
                key, off = _mcap_str(body, off)
                meta[key], off = _mcap_str(body, off)
            msgtype = schemas.get(sid)
            if msgtype is None:
                raise ValueError(f"channel {topic} refers to unknown schema {sid}")
            channels[cid] = (topic, msgtype)
            info = topics.setdefault(topic, TopicInfo(msgtype))
            info.latched |= _latched_from_qos_text(meta.get("offered_qos_profiles", ""))
        elif op == _OP_MESSAGE:
            cid, _seq, log_time, _pub = struct.unpack_from("<HIQQ", body, 0)
            if cid not in channels:
                dropped += 1
                return
            topic, msgtype = channels[cid]
            msgs.append((topic, msgtype, log_time, bytes(body[22:])))

    complete = False
    try:
        for op, body, pos in records(data, 8, "file"):
            if op == _OP_CHUNK:
                _t0, _t1, usize, _crc = struct.unpack_from("<QQQI", body, 0)
                compression, off = _mcap_str(body, 28)
                (clen,) = struct.unpack_from("<Q", body, off)
                inner = _decompress(bytes(body[off + 8:off + 8 + clen]), compression, usize)
                for iop, ibody, _ in records(inner, 0, f"chunk at byte {pos}"):
                    handle(iop, ibody)
                if problem:
                    break
            elif op == _OP_DATA_END:
                complete = True
                break
            else:
                handle(op, body)
    except (struct.error, ValueError, UnicodeDecodeError) as exc:
        problem = f"corrupt record: {exc}"
    if not msgs:
        raise BagError(f"{file}: cut short before any complete chunk; nothing to recover "
                       f"({problem or why})")
    if complete and not problem:
        reason = f"summary unreadable, data complete ({why})"
    else:
        reason = ("cut short: no MCAP summary/footer (the writer was not closed or the file was "
                  f"truncated){'; ' + problem if problem else ''}")
    return _source_from_list(file, "mcap", topics, msgs, reason, {"messages_without_channel": dropped})


def _db3_closed(file: Path) -> tuple[bool, str]:
    """A rosbags/rosbag2 sqlite3 bag is closed when its metadata table has a row."""
    if Path(str(file) + "-journal").exists() or Path(str(file) + "-wal").exists():
        return False, "cut short: an un-committed journal is beside it (the writer was not closed)"
    try:
        con = sqlite3.connect(f"file:{file}?mode=ro", uri=True)
        try:
            tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type='table'")}
            if "metadata" not in tables:
                return True, ""  # older rosbag2 schema without a metadata table: trust it
            (n,) = con.execute("SELECT COUNT(*) FROM metadata").fetchone()
        finally:
            con.close()
    except sqlite3.DatabaseError as exc:
        raise BagError(f"{file}: not a readable sqlite3 database: {exc}") from exc
    return (n > 0), "cut short: its metadata table is empty (the writer was not closed)"


def _recover_db3(file: Path, why: str) -> _Source:
    """Read the committed part of an un-closed sqlite3 bag (on a copy: the journal is rolled
    back there, the original is left untouched)."""
    with tempfile.TemporaryDirectory(prefix="sdfc_bag_") as tmp:
        copy = Path(tmp) / file.name
        shutil.copy2(file, copy)
        for suffix in ("-journal", "-wal", "-shm"):
            side = Path(str(file) + suffix)
            if side.exists():
                shutil.copy2(side, Path(str(copy) + suffix))
        try:
            con = sqlite3.connect(str(copy))
            try:
                rows = con.execute("SELECT id, name, type, offered_qos_profiles FROM topics").fetchall()
                topic_of = {r[0]: (r[1], r[2]) for r in rows}
                topics = {r[1]: TopicInfo(r[2], latched=_latched_from_qos_text(r[3] or "")) for r in rows}
                msgs = [(topic_of[tid][0], topic_of[tid][1], int(t), bytes(data))
                        for tid, t, data in con.execute(
                            "SELECT topic_id, timestamp, data FROM messages ORDER BY timestamp, id")
                        if tid in topic_of]
            finally:
                con.close()
        except sqlite3.DatabaseError as exc:
            raise BagError(f"{file}: un-closed sqlite3 bag is unreadable: {exc}") from exc
    if not msgs:
        raise BagError(f"{file}: {why}, and no message was committed; nothing to recover")
    return _source_from_list(file, "sqlite3", topics, msgs, why)


def _json_payload(raw: bytes, topic: str, t_ns: int, file: Path):
    text = typestore().deserialize_cdr(raw, T_STRING).data
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise BagError(f"{file}: {topic} at t = {t_ns} ns is not JSON: {exc}") from exc


def read_runlog(path) -> RunLog:
    """Read a bag back into a RunLog (streams, events, meta).

    driver_state may arrive as partial messages (one per driver node) for one tick: they are
    merged per tick in joint-index order, and ticks that never got all 7 joints are skipped.
    A bag cut short gives the part that was written, with ``meta["truncated"] = True``,
    ``meta["ticks_recovered"]`` and ``meta["truncated_reason"]``; BagError if nothing is left.
    """
    src = _open_source(path)
    ts = typestore()
    log = RunLog()
    driver_parts: dict[int, dict[int, np.ndarray]] = {}
    width = len(bus.DRIVER_STATE_FIELDS)
    meta: dict | None = None
    seen: dict[str, set] = {}
    for topic, msgtype, t_ns, raw in src.messages():
        stream = STREAM_OF_TOPIC.get(topic)
        typed = stream is not None and bus_messages.KIND_OF_TYPE.get(msgtype) == stream
        if typed or (stream is not None and msgtype == T_ARRAY):
            try:
                data = (np.asarray(bus_messages.array_of_msg(stream, ts.deserialize_cdr(raw, msgtype))) if typed
                        else ts.deserialize_cdr(raw, T_ARRAY).data)
            except FrameError as exc:
                raise BagError(f"{src.file}: {topic} at t = {t_ns} ns: {exc}") from exc
            if data.size == 0:
                raise BagError(f"{src.file}: empty array on {topic} at t = {t_ns} ns")
            if stream != "driver_state":
                # a lock-step graph re-sends a tick while it waits (late subscribers): first copy wins
                ticks_seen = seen.setdefault(stream, set())
                if data[0] in ticks_seen:
                    continue
                ticks_seen.add(data[0])
            if stream == "driver_state":
                if (data.size - 1) % width:
                    raise BagError(f"{src.file}: {topic} at t = {t_ns} ns: length {data.size} is not 1 + n*{width}")
                parts = driver_parts.setdefault(int(data[0]), {})
                for r in data[1:].reshape(-1, width):
                    parts.setdefault(int(r[0]), r)
                continue
            try:
                log.append(stream, data)
            except ValueError as exc:
                raise BagError(f"{src.file}: {topic} at t = {t_ns} ns: {exc}") from exc
        elif topic == TOPIC_EVENTS and msgtype == T_STRING:
            ev = _json_payload(raw, topic, t_ns, src.file)
            log.events.extend(ev if isinstance(ev, list) else [ev])
        elif topic == TOPIC_META and msgtype == T_STRING:
            meta = _json_payload(raw, topic, t_ns, src.file)
    for tick in sorted(driver_parts):
        parts = driver_parts[tick]
        if all(j in parts for j in range(bus.N_JOINTS)):
            log.append("driver_state", np.concatenate([[float(tick)]] + [parts[j] for j in range(bus.N_JOINTS)]))
    log.meta = dict(meta) if isinstance(meta, dict) else {}
    if src.truncated is not None:
        recorded = [log.ticks(s) for s in runlog.STREAMS if log.array(s).size]
        all_ticks = np.unique(np.concatenate(recorded)) if recorded else np.empty(0)
        log.meta.update({"truncated": True, "ticks_recovered": int(all_ticks.size),
                         "truncated_reason": f"{src.file}: {src.truncated}"})
    return log


# --- info -------------------------------------------------------------------------------------
def bag_info(path) -> dict:
    """Summary of a bag: storage, file, topics {name: {type, count, latched}}, message count,
    start/end [ns], duration [s], and whether it was cut short (with the reason)."""
    src = _open_source(path)
    count = sum(t.count for t in src.topics.values())
    duration = (src.end_ns - src.start_ns) / 1e9 if count else 0.0
    return {
        "path": str(path),
        "file": str(src.file),
        "storage": src.storage,
        "size_bytes": src.file.stat().st_size,
        "message_count": count,
        "start_ns": src.start_ns,
        "end_ns": src.end_ns,
        "duration_s": duration,
        "truncated": src.truncated is not None,
        "truncated_reason": src.truncated,
        "topics": {name: {"type": t.msgtype, "count": t.count, "latched": t.latched}
                   for name, t in sorted(src.topics.items())},
    }


def format_bag_info(info: dict) -> str:
    """``ros2 bag info``-like text of :func:`bag_info`'s dict."""
    lines = [
        f"Files:             {info['file']}",
        f"Storage:           {info['storage']}",
        f"Bag size:          {info['size_bytes'] / 1e6:.2f} MB",
        f"Duration:          {info['duration_s']:.3f} s",
    ]
    if info["start_ns"] is not None:
        lines.append(f"Start / end:       {info['start_ns'] / 1e9:.3f} s / {info['end_ns'] / 1e9:.3f} s")
    lines.append(f"Messages:          {info['message_count']}")
    if info["truncated"]:
        lines.append(f"TRUNCATED:         {info['truncated_reason']}")
    width = max((len(t) for t in info["topics"]), default=5)
    lines.append("Topics:")
    for name, t in info["topics"].items():
        latched = "  (latched)" if t["latched"] else ""
        lines.append(f"  {name:<{width}}  {t['type']:<34} {t['count']:>9}{latched}")
    return "\n".join(lines)


# --- playback ---------------------------------------------------------------------------------
def play(path, publish_fn: Callable[[str, str, object], None], rate: float | Callable[[], float] = 1.0,
         clock: bool = True, raw: bool = False, should_stop: Callable[[], bool] | None = None,
         sleep: Callable[[float], None] = time.sleep, now: Callable[[], float] = time.monotonic,
         max_gap_s: float | None = None, on_gap: Callable[[int, int], None] | None = None) -> int:
    """Call ``publish_fn(topic, msgtype, msg)`` for each message in timestamp order, at the
    recorded timing scaled by ``rate`` (2.0 = twice as fast; 0 = as fast as possible).

    ``rate`` may be a callable (re-read per message, so a player can change it live).
    ``clock``: publish ``/clock``; the bag's own /clock messages if it has them, otherwise one
    synthesised before each new timestamp. ``clock=False`` drops /clock. ``raw=True`` passes CDR
    bytes (what rclpy publishers accept) instead of type-store messages. Returns the number of
    messages published. Stops early when ``should_stop()`` turns true.

    ``max_gap_s``: a gap of more than this much bag time [s] between two consecutive messages
    is not waited for (the next message goes out at once and the timing continues from it), so
    a bag whose time jumps (e.g. wall-clock stamps among sim-time ones) still plays to its end;
    ``on_gap(t_prev_ns, t_ns)`` is called for each such gap. None: every gap is waited for.
    """
    rate_of = rate if callable(rate) else (lambda: rate)
    src = _open_source(path)
    has_clock = TOPIC_CLOCK in src.topics
    ts = typestore()
    n = 0
    anchor_wall = anchor_t = None
    anchor_rate = None
    last_clock_t = None
    prev_t = None
    max_gap_ns = None if max_gap_s is None else float(max_gap_s) * 1e9

    def emit(topic, msgtype, payload):
        nonlocal n
        publish_fn(topic, msgtype, payload if raw else ts.deserialize_cdr(payload, msgtype))
        n += 1

    for topic, msgtype, t_ns, payload in src.messages():
        if should_stop is not None and should_stop():
            break
        r = float(rate_of())
        if not math.isfinite(r) or r < 0:
            raise BagError(f"play rate must be a finite number >= 0, got {r!r}")
        gap = max_gap_ns is not None and prev_t is not None and t_ns - prev_t > max_gap_ns
        if gap and on_gap is not None:
            on_gap(prev_t, t_ns)
        prev_t = t_ns
        if r > 0:
            if anchor_wall is None or r != anchor_rate or gap:
                anchor_wall, anchor_t, anchor_rate = now(), t_ns, r
            wait = anchor_wall + (t_ns - anchor_t) / 1e9 / r - now()
            if wait > 0:
                sleep(wait)
        else:
            anchor_wall = None
        if topic == TOPIC_CLOCK:
            if clock:
                emit(topic, msgtype, payload)
            continue
        if clock and not has_clock and t_ns != last_clock_t:
            emit(TOPIC_CLOCK, T_CLOCK, bytes(ts.serialize_cdr(clock_msg(t_ns), T_CLOCK)))
            last_clock_t = t_ns
        emit(topic, msgtype, payload)
    return n
