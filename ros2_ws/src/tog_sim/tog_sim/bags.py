"""Episode bags: rosbag2 bags in MCAP storage, written with rosbags, read with rosbags or mcap.

ROS-free: the recorder node hands this module the raw CDR bytes it received from raw
subscriptions (``rclpy.serialize_message`` output carries trailing bytes that rosbags
rejects), and the replay and summary tools read bags back without ROS.

One bag per episode, closed at the episode's end. rosbags would keep messages in an
in-memory chunk until it passes 1 MiB; ``EpisodeBagWriter`` closes the chunk and writes it to
the file at least every ``FLUSH_PERIOD_S`` (and every ``CHUNK_BYTES``), so a writer killed
mid-episode loses at most the last second. The summary, ``metadata.yaml`` and the MCAP
``rosbag2`` metadata record (custom data included) are written at ``close()``; what is known
when the bag opens (object, intent, seed) goes at once into ``episode.json`` beside it. A bag
whose writer died is read here as *incomplete*, and ``reindex`` (``ros2 run tog_sim
bag_reindex BAG``) rebuilds it into a closed bag (summary, ``metadata.yaml``, custom data from
``episode.json``) that both readers open.
"""

from __future__ import annotations

import json
import os
import shutil
import struct
import time
from dataclasses import dataclass, field
from pathlib import Path

from mcap.exceptions import McapError
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from tog_sim.topics import TOPIC_TYPES

MIN_FREE_BYTES = 64 * 1024 * 1024
"""A record directory with less free space than this is refused before the episode starts."""

FLUSH_PERIOD_S = 1.0
"""An open bag's messages reach the file (chunk closed, written out) at least this often."""
CHUNK_BYTES = 256 * 1024
"""...and whenever the open chunk grows past this."""
START_METADATA_FILE = "episode.json"
"""Beside the .mcap: what is known about the episode when its bag opens (for ``reindex``)."""

_INTERFACE_DIRS = ("msg",)


class BagError(RuntimeError):
    """A bag cannot be written or read; the message says which path and what to do."""


def _interface_roots() -> list[Path]:
    """Where the .msg files of our workspace packages live: installed share dirs, then sources."""
    roots: list[Path] = []
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    except ImportError:  # ROS-free use: read the source tree
        get_package_share_directory = None
    for package in ("tog_msgs", "tf2_msgs"):
        if get_package_share_directory is not None:
            try:
                roots.append(Path(get_package_share_directory(package)))
                continue
            except (PackageNotFoundError, ValueError, OSError):  # not installed, or no AMENT_PREFIX_PATH
                pass
        for candidate in (Path(__file__).resolve().parents[2] / package,
                          Path(__file__).resolve().parents[4] / "compat" / package):
            if candidate.is_dir():
                roots.append(candidate)
    return roots


def tog_typestore():
    """rosbags typestore for ROS 2 Jazzy plus the tog_msgs message types (from their .msg files)."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types: dict = {}
    for root in _interface_roots():
        package = root.name
        for sub in _INTERFACE_DIRS:
            for path in sorted((root / sub).glob("*.msg")):
                name = f"{package}/{sub}/{path.stem}"
                if name not in store.types:
                    types.update(get_types_from_msg(path.read_text(), name))
    store.register(types)
    missing = sorted(t for t in TOPIC_TYPES.values() if t not in store.types)
    if missing:
        raise BagError(f"no message definition for {', '.join(missing)}: build the workspace (make setup)")
    return store


def reliable_qos(depth: int, transient_local: bool = False) -> Qos:
    """The QoS profile stored as a connection's offered profile."""
    return Qos(QosHistory.KEEP_LAST, depth, QosReliability.RELIABLE,
               QosDurability.TRANSIENT_LOCAL if transient_local else QosDurability.VOLATILE,
               QosTime(0, 0), QosTime(0, 0), QosLiveliness.AUTOMATIC, QosTime(0, 0), False)


def check_writable(directory: Path, min_free_bytes: int = MIN_FREE_BYTES) -> None:
    """Raise BagError unless ``directory`` can be created/written and has room for a bag."""
    directory = Path(directory)
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise BagError(f"record directory {directory} cannot be created: {exc.strerror}; "
                       "choose a writable directory with --record DIR") from None
    if not os.access(directory, os.W_OK | os.X_OK):
        raise BagError(f"record directory {directory} is not writable; choose another with --record DIR")
    free = shutil.disk_usage(directory).free
    if free < min_free_bytes:
        raise BagError(f"record directory {directory} has {free / 2**20:.0f} MiB free, "
                       f"less than the {min_free_bytes / 2**20:.0f} MiB an episode bag may need")


class EpisodeBagWriter:
    """One episode's bag: add topics, write raw CDR messages stamped in sim time, close once.

    ``custom`` metadata (strings) lands in metadata.yaml and in the MCAP file's ``rosbag2``
    metadata record at close, so a reader given only the .mcap sees it too.
    """

    def __init__(self, path: Path, topics: dict[str, str], typestore, qos_depth: int = 1000,
                 transient_local: tuple[str, ...] = (), start_custom: dict[str, str] | None = None):
        self.path = Path(path)
        self._typestore = typestore
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        if start_custom:
            (self.path / START_METADATA_FILE).write_text(json.dumps(start_custom, sort_keys=True))
        self._connections = {}
        for topic, msgtype in topics.items():
            qos = reliable_qos(qos_depth, transient_local=topic in transient_local)
            self._connections[topic] = self._writer.add_connection(
                topic, msgtype, typestore=typestore, serialization_format="cdr", offered_qos_profiles=[qos])
        self.counts: dict[str, int] = dict.fromkeys(topics, 0)
        self.closed = False
        self._flushed_at = time.monotonic()

    def write(self, topic: str, stamp_ns: int, data: bytes) -> None:
        """Append one raw CDR message on ``topic`` at sim time ``stamp_ns`` (OSError when the disk is full)."""
        self.append(topic, stamp_ns, data)
        self.flush_if_due()

    def append(self, topic: str, stamp_ns: int, data: bytes) -> None:
        """``write`` without the periodic flush (for rewriting a whole bag at once)."""
        if self.closed:
            raise BagError(f"bag {self.path} is closed")
        self._writer.write(self._connections[topic], int(stamp_ns), bytes(data))
        self.counts[topic] += 1

    def flush_if_due(self) -> None:
        """``flush()`` once ``FLUSH_PERIOD_S`` passed since the last one, or the open chunk passed ``CHUNK_BYTES``."""
        storage = self._writer.storage
        if not self.closed and (time.monotonic() - self._flushed_at >= FLUSH_PERIOD_S
                                or storage.chunk.bio.tell() >= CHUNK_BYTES):
            self.flush()

    def flush(self) -> None:
        """Write the open chunk (and its message index) to the file: from then on it survives the
        writer's process being killed (the kernel holds it; a power cut is another matter, and
        an fsync here would stall the node's callbacks on a slow disk).

        Uses rosbags' MCAP storage writer (0.11.9: ``storage.close_chunk``, ``storage.bio``):
        ``close()`` later writes the summary over every chunk, the early ones included."""
        storage = self._writer.storage
        if storage.chunk.bio.tell():
            storage.close_chunk()
        storage.bio.flush()
        self._flushed_at = time.monotonic()

    def close(self, custom: dict[str, str]) -> Path:
        """Write custom metadata, the summary and metadata.yaml; return the .mcap path."""
        if not self.closed:
            for key, value in custom.items():
                self._writer.set_custom_data(str(key), str(value))
            self._writer.close()
            self.closed = True
        return mcap_file(self.path)

    def abort(self) -> None:
        """Drop the bag without finishing it (the summary tool lists it as incomplete)."""
        if not self.closed:
            self.closed = True
            try:
                self._writer.abort()
            except OSError:
                pass  # the disk is full: closing flushes the file's buffer, which cannot land; the fd is closed


def mcap_file(bag: Path) -> Path:
    """The .mcap file of a bag directory (or the file itself)."""
    bag = Path(bag)
    if bag.is_file():
        return bag
    files = sorted(bag.glob("*.mcap"))
    if not files:
        raise BagError(f"{bag} holds no .mcap file: not an MCAP rosbag2 bag")
    return files[0]


@dataclass
class BagContents:
    """What a reader got out of a bag."""

    counts: dict[str, int]
    custom: dict[str, str]
    messages: dict[str, list] = field(default_factory=dict)  # topic -> [(stamp_ns, decoded message)]
    complete: bool = True
    error: str = ""


def read_rosbags(bag: Path, topics: tuple[str, ...] | None = None, decode: bool = True,
                 any_reader: bool = False) -> BagContents:
    """Read a closed bag with rosbags' Reader (our typestore) or AnyReader (the bag's own definitions)."""
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import Reader

    bag = Path(bag)
    if any_reader:
        reader_cm = AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY))
    else:
        reader_cm = Reader(bag)
    store = None if any_reader else tog_typestore()
    with reader_cm as reader:
        counts: dict[str, int] = {}
        messages: dict[str, list] = {}
        conns = [c for c in reader.connections if topics is None or c.topic in topics]
        for conn, stamp, raw in reader.messages(connections=conns):
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            if decode:
                msg = reader.deserialize(raw, conn.msgtype) if any_reader else store.deserialize_cdr(raw, conn.msgtype)
                messages.setdefault(conn.topic, []).append((stamp, msg))
        meta = (reader.readers[0] if any_reader else reader).storage.metadata  # no public accessor in 0.11
        custom = dict(meta.custom or {})
    return BagContents(counts=counts, custom=custom, messages=messages)


def read_mcap(bag: Path, topics: tuple[str, ...] | None = None, decode: bool = True) -> BagContents:
    """Read with the mcap library and mcap_ros2's decoder; custom data from the rosbag2 record.

    A closed bag is read through its index. A bag that was never closed (no metadata.yaml,
    no summary) is streamed record by record up to the first damaged one: the result holds
    the chunks that reached the disk, with ``complete=False`` and the reason in ``error``.
    """
    path = mcap_file(bag)
    closed = Path(bag).is_file() or (Path(bag) / "metadata.yaml").is_file()
    if closed:
        try:
            return _read_indexed(path, topics, decode)
        except (McapError, struct.error, EOFError, ValueError):
            pass  # damaged after closing: fall back to streaming what is there
    contents = _read_streamed(path, topics, decode)
    if not closed and contents.complete:
        contents.complete, contents.error = False, "no metadata.yaml: the bag was never closed"
    return contents


def _rosbag2_custom(metadata: dict) -> dict[str, str]:
    import yaml

    info = yaml.safe_load(metadata.get("serialized_metadata", "")) or {}
    return dict(info.get("custom_data") or {})


def _read_indexed(path: Path, topics, decode) -> BagContents:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    counts: dict[str, int] = {}
    messages: dict[str, list] = {}
    custom: dict[str, str] = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        if decode:
            for _schema, channel, message, decoded in reader.iter_decoded_messages(topics=topics):
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
                messages.setdefault(channel.topic, []).append((message.log_time, decoded))
        else:
            for _schema, channel, _message in reader.iter_messages(topics=topics):
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
        for record in reader.iter_metadata():
            if record.name == "rosbag2":
                custom = _rosbag2_custom(record.metadata)
    return BagContents(counts=counts, custom=custom, messages=messages)


def _read_streamed(path: Path, topics, decode) -> BagContents:
    from mcap.records import Channel, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader
    from mcap_ros2.decoder import DecoderFactory

    factory = DecoderFactory()
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    decoders: dict[int, object] = {}
    contents = BagContents(counts={}, custom={})
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f, validate_crcs=True).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Metadata) and record.name == "rosbag2":
                    contents.custom = _rosbag2_custom(record.metadata)
                elif isinstance(record, Message):
                    channel = channels[record.channel_id]
                    if topics is not None and channel.topic not in topics:
                        continue
                    contents.counts[channel.topic] = contents.counts.get(channel.topic, 0) + 1
                    if decode:
                        if record.channel_id not in decoders:
                            decoders[record.channel_id] = factory.decoder_for(
                                channel.message_encoding, schemas.get(channel.schema_id))
                        contents.messages.setdefault(channel.topic, []).append(
                            (record.log_time, decoders[record.channel_id](record.data)))
        except (McapError, struct.error, EOFError, ValueError, KeyError) as exc:
            contents.complete, contents.error = False, f"{type(exc).__name__}: {exc}"
    return contents


@dataclass
class RawMessage:
    """One message as an unclosed bag holds it."""

    topic: str
    msgtype: str
    log_time_ns: int
    data: bytes


def read_raw_streamed(path: Path) -> tuple[list[RawMessage], str]:
    """Every message of an .mcap up to its first damaged record (truncated, or a chunk whose CRC does
    not match), undecoded; and why it stopped ('' at the end). Our own bags' chunks carry no CRC
    (rosbags' writer writes 0: not checked), so a byte garbled inside a message body goes unseen;
    the CRC check applies to bags of writers that compute one (``ros2 bag record`` with mcap)."""
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    out: list[RawMessage] = []
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f, validate_crcs=True).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    channel = channels[record.channel_id]
                    out.append(RawMessage(channel.topic, schemas[channel.schema_id].name, record.log_time,
                                          bytes(record.data)))
        except (McapError, struct.error, EOFError, ValueError, KeyError) as exc:
            return out, f"{type(exc).__name__}: {exc}"
    return out, ""


def reindex(bag: Path, transient_local: tuple[str, ...] = ()) -> dict:
    """Rebuild a bag whose writer died (no metadata.yaml), or a closed bag whose .mcap was damaged
    since (truncated, or a chunk failing its CRC): every message before the damage, rewritten into
    a closed bag (summary, metadata.yaml, the ``rosbag2`` record; custom data from the old
    metadata.yaml and ``episode.json``, plus ``recovered_by``), its .mcap named after the bag directory as it is now (a renamed bag
    gets a consistent name). The damaged file is kept beside it as ``<old name>.unindexed``, a
    closed bag's old ``metadata.yaml`` as ``metadata.yaml.damaged``. Returns a report (messages per
    topic, why the old file ended). A closed, whole bag is refused: nothing to reindex."""
    bag = Path(bag)
    if not bag.is_dir():
        raise BagError(f"{bag} is not a bag directory")
    damaged = mcap_file(bag)
    messages, stopped = read_raw_streamed(damaged)
    closed = (bag / "metadata.yaml").is_file()
    if closed and not stopped:
        raise BagError(f"{bag} has a metadata.yaml and its .mcap is whole: it was closed, nothing to reindex")
    if not messages:
        raise BagError(f"{damaged} holds no complete message ({stopped or 'empty'}): nothing to recover")
    custom: dict[str, str] = _closed_bag_custom(bag / "metadata.yaml") if closed else {}
    if (bag / START_METADATA_FILE).is_file():
        try:
            custom.update({str(k): str(v) for k, v in json.loads((bag / START_METADATA_FILE).read_text()).items()})
        except (ValueError, AttributeError):
            pass
    topics = {m.topic: m.msgtype for m in messages}
    staging = bag.parent / f".{bag.name}.reindex"
    shutil.rmtree(staging, ignore_errors=True)
    staging.mkdir()
    try:
        writer = EpisodeBagWriter(staging / bag.name, topics, tog_typestore(), transient_local=transient_local)
        for m in messages:
            writer.append(m.topic, m.log_time_ns, m.data)
        written = writer.close({**custom, "recovered_by": "bag_reindex",
                                "recovered_messages": str(len(messages))})
        damaged.rename(damaged.with_name(damaged.name + ".unindexed"))
        if closed:
            (bag / "metadata.yaml").rename(bag / "metadata.yaml.damaged")
        written.rename(bag / written.name)  # the name metadata.yaml records
        (staging / bag.name / "metadata.yaml").rename(bag / "metadata.yaml")
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return {"bag": str(bag), "messages": len(messages), "counts": dict(writer.counts),
            "old_file_ended": stopped or "at a record boundary", "custom": custom}


def _closed_bag_custom(metadata_yaml: Path) -> dict[str, str]:
    """The custom data a closed bag's metadata.yaml records ({} if it cannot be read)."""
    import yaml

    try:
        info = yaml.safe_load(metadata_yaml.read_text())["rosbag2_bagfile_information"]
        return {str(k): str(v) for k, v in (info.get("custom_data") or {}).items()}
    except (OSError, yaml.YAMLError, KeyError, TypeError, AttributeError):
        return {}


def episode_metadata(**fields) -> dict[str, str]:
    """Custom-data strings for an episode bag (non-strings JSON-encoded)."""
    return {k: v if isinstance(v, str) else json.dumps(v) for k, v in fields.items()}
