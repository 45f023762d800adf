"""rosbag2 bags in MCAP storage: write, read, check and recover, in pure Python.

A bag is what ``ros2 bag record -s mcap`` makes: a directory holding ``metadata.yaml``
(rosbag2 metadata, version 9, as Jazzy writes it) and one ``<dir>_0.mcap`` file in the
``ros2`` MCAP profile:

* one ``ros2msg`` schema per message type, named ``pkg/msg/Name``, holding the full
  definition: the type's ``.msg`` text, then each dependency (depth first, once each)
  after a line of 80 ``=`` and ``MSG: pkg/Name``;
* one ``cdr`` channel per topic, its metadata ``offered_qos_profiles`` (YAML list of
  the publishers' QoS, enums as lowercase names as in version 9) and
  ``topic_type_hash`` (RIHS01 hash from the ``.json`` type description, if found);
* messages with log time [ns] from the recorder's clock (sim time in a sim-time run),
  publish time and sequence number from the publisher;
* chunks compressed with zstd, lz4 or none; summary, indexes and statistics at the end;
  a ``rosbag2`` metadata record with the serialized metadata.

Nothing here imports rclpy: messages go in and out as serialized CDR bytes
(:class:`BagWriter`, :meth:`BagReader.messages`) or decoded by ``mcap_ros2``
(:meth:`BagReader.decoded`). A bag left without its summary (the recorder got
SIGKILL) is rewritten into a new valid bag by :func:`recover`, which reads every
complete chunk and never modifies its input. Every problem with an input file is a
:class:`BagError` whose message is one line naming the file and what is wrong.
"""

from __future__ import annotations

import json
import os
import sys
import zlib
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, NamedTuple

import yaml

__all__ = [
    "COMPRESSIONS",
    "METADATA_VERSION",
    "BagError",
    "BagReader",
    "BagWriter",
    "RawMessage",
    "RecoverResult",
    "TopicInfo",
    "bag_info",
    "make_qos",
    "message_definition",
    "recover",
    "share_dirs",
    "type_description_hash",
]

#: Chunk compressions a bag may use (MCAP chunk compression, storage-internal).
COMPRESSIONS: tuple[str, ...] = ("zstd", "lz4", "none")
#: rosbag2 metadata version written (Jazzy).
METADATA_VERSION = 9
_STORAGE_ID = "mcap"
_PROFILE = "ros2"
_DELIMITER = "=" * 80
_BUILTIN_TYPES = frozenset(
    "bool byte char float32 float64 int8 uint8 int16 uint16 int32 uint32 int64 uint64 "
    "string wstring".split()
)
_MAGIC = b"\x89MCAP0\r\n"


class BagError(ValueError):
    """An input bag is unusable; the message is one line saying which file and why."""


class RawMessage(NamedTuple):
    """One recorded message, still serialized."""

    topic: str
    log_time_ns: int
    publish_time_ns: int
    sequence: int
    data: bytes


@dataclass(frozen=True)
class TopicInfo:
    """A topic of a bag.

    Attributes
    ----------
    name : str
        Fully qualified topic name (``/isp/gyro``).
    type : str
        Message type, ``pkg/msg/Name``.
    message_count : int
    offered_qos_profiles : tuple of dict
        Publishers' QoS in the rosbag2 version-9 form (see :func:`make_qos`).
    type_description_hash : str
        ``RIHS01_...`` or empty when unknown.
    definition : str
        Full ``ros2msg`` definition stored in the schema.
    """

    name: str
    type: str
    message_count: int
    offered_qos_profiles: tuple[dict[str, Any], ...]
    type_description_hash: str
    definition: str


# ----------------------------------------------------------------------------- definitions
def share_dirs() -> list[Path]:
    """Directories searched for ``<pkg>/msg/<Name>.msg``: each ``$AMENT_PREFIX_PATH``
    prefix's ``share`` and this interpreter's ``sys.prefix/share``."""
    out: list[Path] = []
    for prefix in filter(None, os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)):
        out.append(Path(prefix) / "share")
    out.append(Path(sys.prefix) / "share")
    return out


def _split_type(type_name: str) -> tuple[str, str]:
    parts = type_name.split("/")
    if len(parts) == 3 and parts[1] == "msg":
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise ValueError(f"message type must be 'pkg/msg/Name' or 'pkg/Name', got {type_name!r}")


def _find_interface_file(type_name: str, suffix: str, dirs: Sequence[Path]) -> Path | None:
    pkg, name = _split_type(type_name)
    for d in dirs:
        cand = d / pkg / "msg" / f"{name}{suffix}"
        if cand.is_file():
            return cand
    return None


def _field_types(text: str, pkg: str) -> list[str]:
    """Non-builtin field types of a .msg text, as ``pkg/Name`` (constants skipped)."""
    out: list[str] = []
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.split()
        if len(parts) < 2 or "=" in parts[1] or (len(parts) > 2 and parts[2].startswith("=")):
            continue  # constant (TYPE NAME=VALUE) or malformed
        base = parts[0].split("[", 1)[0].split("<=", 1)[0]
        if base in _BUILTIN_TYPES:
            continue
        if base == "Header":
            out.append("std_msgs/Header")
        elif "/" in base:
            p, n = _split_type(base)
            out.append(f"{p}/{n}")
        else:
            out.append(f"{pkg}/{base}")
    return out


def message_definition(type_name: str, dirs: Sequence[Path] | None = None) -> str:
    """Full ``ros2msg`` definition of a message type, in the rosbag2 layout.

    Parameters
    ----------
    type_name : str
        ``pkg/msg/Name`` (or ``pkg/Name``).
    dirs : sequence of path, optional
        ``share`` directories to search (default :func:`share_dirs`).

    Returns
    -------
    str
        The type's ``.msg`` text, then for each dependency (depth first, once each) a
        line of 80 ``=``, ``MSG: pkg/Name`` and that type's text.

    Raises
    ------
    ValueError
        If the ``.msg`` file of the type or of a dependency is not found.
    """
    search = list(share_dirs() if dirs is None else dirs)
    pkg, name = _split_type(type_name)
    seen: set[str] = {f"{pkg}/{name}"}
    parts: list[str] = []

    def load(t: str) -> str:
        path = _find_interface_file(t, ".msg", search)
        if path is None:
            raise ValueError(
                f"no definition of {t} (looked for {t.split('/')[0]}/msg/"
                f"{t.split('/')[-1]}.msg under {', '.join(map(str, search))})"
            )
        return path.read_text()

    def visit(t: str, text: str) -> None:
        for dep in _field_types(text, t.split("/")[0]):
            if dep in seen:
                continue
            seen.add(dep)
            dep_text = load(dep)
            parts.append(f"{_DELIMITER}\nMSG: {dep}\n{dep_text}")
            visit(dep, dep_text)

    top = load(f"{pkg}/{name}")
    visit(f"{pkg}/{name}", top)
    body = top if top.endswith("\n") else top + "\n"
    return body + "".join(p if p.endswith("\n") else p + "\n" for p in parts)


def type_description_hash(type_name: str, dirs: Sequence[Path] | None = None) -> str:
    """``RIHS01_...`` type hash from the type's ``.json`` description, or ``""``."""
    search = list(share_dirs() if dirs is None else dirs)
    path = _find_interface_file(type_name, ".json", search)
    if path is None:
        return ""
    pkg, name = _split_type(type_name)
    try:
        doc = json.loads(path.read_text())
        for entry in doc.get("type_hashes", []):
            if entry.get("type_name") == f"{pkg}/msg/{name}":
                return str(entry["hash_string"])
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return ""
    return ""


# ----------------------------------------------------------------------------- QoS
_INFINITE = {"sec": 9223372036, "nsec": 854775807}  # RMW_DURATION_INFINITE, as rosbag2 writes


def make_qos(
    depth: int,
    reliability: str = "reliable",
    durability: str = "volatile",
    history: str = "keep_last",
    liveliness: str = "automatic",
    deadline_ns: int | None = None,
    lifespan_ns: int | None = None,
    liveliness_lease_ns: int | None = None,
    avoid_ros_namespace_conventions: bool = False,
) -> dict[str, Any]:
    """One QoS profile as rosbag2 (metadata version 9) stores it.

    Durations are ``{"sec", "nsec"}``; ``None`` means infinite (the DDS default).
    """

    def dur(ns: int | None) -> dict[str, int]:
        if ns is None or ns <= 0 or ns >= 2**63 - 1:
            return dict(_INFINITE)
        sec, nsec = divmod(int(ns), 1_000_000_000)
        return {"sec": sec, "nsec": nsec}

    for label, value, allowed in (
        ("reliability", reliability, ("reliable", "best_effort", "system_default")),
        ("durability", durability, ("volatile", "transient_local", "system_default")),
        ("history", history, ("keep_last", "keep_all", "system_default")),
        ("liveliness", liveliness, ("automatic", "manual_by_topic", "system_default")),
    ):
        if value not in allowed:
            raise ValueError(f"QoS {label} must be one of {allowed}, got {value!r}")
    return {
        "history": history,
        "depth": int(depth),
        "reliability": reliability,
        "durability": durability,
        "deadline": dur(deadline_ns),
        "lifespan": dur(lifespan_ns),
        "liveliness": liveliness,
        "liveliness_lease_duration": dur(liveliness_lease_ns),
        "avoid_ros_namespace_conventions": bool(avoid_ros_namespace_conventions),
    }


def _qos_yaml(profiles: Sequence[Mapping[str, Any]]) -> str:
    if not profiles:
        return ""
    return yaml.safe_dump([dict(p) for p in profiles], sort_keys=False).strip()


# ----------------------------------------------------------------------------- writer
class BagWriter:
    """Write a rosbag2 MCAP bag (a new directory) from serialized CDR messages.

    Parameters
    ----------
    path : path
        Bag directory to create; must not exist (or be empty).
    compression : {"zstd", "lz4", "none"}
        Chunk compression.
    chunk_size_bytes : int
        Uncompressed chunk size; a chunk is written when it exceeds this. After a
        SIGKILL at most the chunk in progress (and anything since the last
        :meth:`flush`) is lost.
    ros_distro : str
        Written into the metadata.

    Examples
    --------
    >>> w = BagWriter("run1", compression="zstd")              # doctest: +SKIP
    >>> w.add_topic("/isp/gyro", "sensor_msgs/msg/Imu", [make_qos(10)])
    >>> w.write("/isp/gyro", cdr_bytes, log_time_ns=1_000_000)
    >>> w.close()
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        compression: str = "zstd",
        chunk_size_bytes: int = 1 << 20,
        ros_distro: str = "jazzy",
    ) -> None:
        from mcap.writer import CompressionType, Writer

        if compression not in COMPRESSIONS:
            raise ValueError(f"compression must be one of {COMPRESSIONS}, got {compression!r}")
        if chunk_size_bytes < 1024:
            raise ValueError(f"chunk_size_bytes must be >= 1024, got {chunk_size_bytes}")
        self.path = Path(path)
        if self.path.exists() and (not self.path.is_dir() or any(self.path.iterdir())):
            raise ValueError(f"bag directory {self.path} already exists and is not empty")
        self.path.mkdir(parents=True, exist_ok=True)
        self.compression = compression
        self.ros_distro = ros_distro
        self.file_name = f"{self.path.resolve().name}_0.mcap"
        self._stream: IO[bytes] = open(self.path / self.file_name, "wb")
        ctype = {
            "zstd": CompressionType.ZSTD,
            "lz4": CompressionType.LZ4,
            "none": CompressionType.NONE,
        }[compression]
        self._writer = Writer(self._stream, chunk_size=chunk_size_bytes, compression=ctype)
        self._writer.start(profile=_PROFILE, library="isp_core.bag")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._topics: dict[str, dict[str, Any]] = {}
        self._counts: dict[int, int] = {}
        self._t_min: int | None = None
        self._t_max: int | None = None
        self._closed = False

    # context manager
    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def topics(self) -> tuple[str, ...]:
        """Topics added so far."""
        return tuple(self._channels)

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return sum(self._counts.values())

    def add_topic(
        self,
        name: str,
        type_name: str,
        offered_qos_profiles: Sequence[Mapping[str, Any]] = (),
        definition: str | None = None,
        type_hash: str | None = None,
    ) -> int:
        """Add a topic (an MCAP channel); returns its channel id.

        Parameters
        ----------
        name : str
            Fully qualified topic name.
        type_name : str
            ``pkg/msg/Name``.
        offered_qos_profiles : sequence of dict
            Publishers' QoS (:func:`make_qos` form).
        definition : str, optional
            Full ``ros2msg`` text; default :func:`message_definition`.
        type_hash : str, optional
            ``RIHS01_...``; default :func:`type_description_hash`.
        """
        if self._closed:
            raise ValueError("bag is closed")
        if name in self._channels:
            raise ValueError(f"topic {name} already added")
        if not name.startswith("/"):
            raise ValueError(f"topic name must be fully qualified (start with /), got {name!r}")
        pkg, short = _split_type(type_name)
        full_type = f"{pkg}/msg/{short}"
        schema_id = self._schemas.get(full_type)
        if schema_id is None:
            text = message_definition(full_type) if definition is None else definition
            schema_id = self._writer.register_schema(full_type, "ros2msg", text.encode())
            self._schemas[full_type] = schema_id
        th = type_description_hash(full_type) if type_hash is None else type_hash
        meta = {"offered_qos_profiles": _qos_yaml(offered_qos_profiles), "topic_type_hash": th}
        cid = self._writer.register_channel(name, "cdr", schema_id, meta)
        self._channels[name] = cid
        self._counts[cid] = 0
        self._topics[name] = {
            "name": name,
            "type": full_type,
            "serialization_format": "cdr",
            "offered_qos_profiles": [dict(p) for p in offered_qos_profiles],
            "type_description_hash": th,
        }
        return int(cid)

    def write(
        self,
        topic: str,
        data: bytes,
        log_time_ns: int,
        publish_time_ns: int | None = None,
        sequence: int = 0,
    ) -> None:
        """Append one serialized (CDR) message of an added topic."""
        cid = self._channels[topic]
        self._writer.add_message(
            cid,
            log_time_ns,
            data,
            log_time_ns if publish_time_ns is None else publish_time_ns,
            sequence & 0xFFFFFFFF,
        )
        self._counts[cid] += 1
        if self._t_min is None or log_time_ns < self._t_min:
            self._t_min = log_time_ns
        if self._t_max is None or log_time_ns > self._t_max:
            self._t_max = log_time_ns

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """An MCAP metadata record (string -> string), e.g. the run's parameters."""
        self._writer.add_metadata(name, {str(k): str(v) for k, v in data.items()})

    def flush(self) -> None:
        """Close the chunk in progress and push it to the file (survives a SIGKILL)."""
        self._writer.flush()  # type: ignore[no-untyped-call]

    def metadata(self) -> dict[str, Any]:
        """The ``rosbag2_bagfile_information`` mapping of what was written so far."""
        start = self._t_min or 0
        duration = (self._t_max or 0) - start
        count = self.message_count
        topics = [
            {"topic_metadata": self._topics[n], "message_count": self._counts[cid]}
            for n, cid in self._channels.items()
        ]
        return {
            "version": METADATA_VERSION,
            "storage_identifier": _STORAGE_ID,
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": count,
            "topics_with_message_count": topics,
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self.file_name],
            "files": [
                {
                    "path": self.file_name,
                    "starting_time": {"nanoseconds_since_epoch": start},
                    "duration": {"nanoseconds": duration},
                    "message_count": count,
                }
            ],
            "custom_data": None,
            "ros_distro": self.ros_distro,
        }

    def close(self) -> Path:
        """Write the summary and ``metadata.yaml``; returns the metadata path. Idempotent."""
        meta_path = self.path / "metadata.yaml"
        if self._closed:
            return meta_path
        self._closed = True
        info = {"rosbag2_bagfile_information": self.metadata()}
        text = yaml.safe_dump(info, sort_keys=False)
        self._writer.add_metadata(
            "rosbag2", {"serialized_metadata": text, "ROS_DISTRO": self.ros_distro}
        )
        self._writer.finish()  # type: ignore[no-untyped-call]
        self._stream.flush()
        os.fsync(self._stream.fileno())
        self._stream.close()
        tmp = meta_path.with_suffix(".yaml.tmp")
        tmp.write_text(text)
        tmp.replace(meta_path)
        return meta_path


# ----------------------------------------------------------------------------- reader
def _locate(path: Path) -> tuple[Path, Path | None, dict[str, Any] | None]:
    """(mcap file, bag dir or None, metadata mapping or None) of a bag dir or .mcap file."""
    if not path.exists():
        raise BagError(f"{path}: no such file or directory")
    if path.is_file():
        return path, None, None
    meta_file = path / "metadata.yaml"
    if not meta_file.is_file():
        mcaps = sorted(path.glob("*.mcap"))
        if len(mcaps) == 1:
            raise BagError(
                f"{path}: no metadata.yaml (the recording was not closed: killed?); "
                f"rewrite it with `isp_record recover {path} NEW_DIR` or isp_core.bag.recover()"
            )
        raise BagError(f"{path}: not a rosbag2 bag (no metadata.yaml, no single .mcap file)")
    try:
        doc = yaml.safe_load(meta_file.read_text())
        info = doc["rosbag2_bagfile_information"]
        version = int(info["version"])
        storage = str(info["storage_identifier"])
        files = [str(f) for f in info["relative_file_paths"]]
    except (yaml.YAMLError, OSError, KeyError, TypeError, ValueError) as exc:
        raise BagError(f"{meta_file}: not valid rosbag2 metadata ({type(exc).__name__})") from None
    if version > METADATA_VERSION:
        raise BagError(f"{meta_file}: rosbag2 metadata version {version} is newer than 9")
    if storage != _STORAGE_ID:
        raise BagError(f"{path}: storage {storage!r} is not supported (only mcap)")
    if len(files) != 1:
        raise BagError(f"{path}: {len(files)} storage files; only single-file bags are supported")
    mcap_path = path / Path(files[0]).name
    if not mcap_path.is_file():
        raise BagError(f"{path}: storage file {files[0]} listed in metadata.yaml is missing")
    return mcap_path, path, info


def _check_magic(mcap_path: Path) -> None:
    with open(mcap_path, "rb") as f:
        head = f.read(8)
        if head != _MAGIC:
            raise BagError(f"{mcap_path}: not an MCAP file (bad magic bytes)")
        f.seek(0, os.SEEK_END)
        size = f.tell()
        if size < 16:
            raise BagError(f"{mcap_path}: truncated MCAP file ({size} bytes)")
        f.seek(size - 8)
        if f.read(8) != _MAGIC:
            raise BagError(
                f"{mcap_path}: truncated MCAP file (no footer: the recording was not closed); "
                "rewrite its complete chunks with `isp_record recover SRC NEW_DIR` "
                "or isp_core.bag.recover()"
            )


class BagReader:
    """Read a rosbag2 MCAP bag (directory, or a bare ``.mcap`` file).

    Opening checks the container (magic, footer, summary, profile, encodings) and
    raises :class:`BagError` with a one-line reason when it is unusable. The file is
    opened read-only and never modified.

    Attributes
    ----------
    path : Path
        What was given.
    mcap_path : Path
        The storage file.
    topics : dict of str to TopicInfo
    message_count, start_ns, end_ns : int
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        from mcap.exceptions import McapError
        from mcap.reader import SeekingReader

        self.path = Path(path)
        self.mcap_path, self.bag_dir, self.info = _locate(self.path)
        _check_magic(self.mcap_path)
        self._file: IO[bytes] = open(self.mcap_path, "rb")
        try:
            self._reader = SeekingReader(self._file, validate_crcs=True)
            header = self._reader.get_header()
            summary = self._reader.get_summary()
        except (McapError, ValueError, EOFError, OSError, AssertionError, KeyError) as exc:
            self._file.close()
            raise BagError(
                f"{self.mcap_path}: corrupt MCAP file ({type(exc).__name__}: "
                f"{str(exc).splitlines()[0] if str(exc) else 'unreadable'}); "
                "try `isp_record recover SRC NEW_DIR`"
            ) from None
        if summary is None:
            self._file.close()
            raise BagError(
                f"{self.mcap_path}: MCAP file has no summary (not closed); "
                "try `isp_record recover SRC NEW_DIR`"
            )
        if header.profile != _PROFILE:
            self._file.close()
            raise BagError(
                f"{self.mcap_path}: MCAP profile {header.profile!r} is not 'ros2' "
                "(not a rosbag2 file)"
            )
        self._summary = summary
        stats = summary.statistics
        counts: dict[int, int] = dict(stats.channel_message_counts) if stats else {}
        self.topics: dict[str, TopicInfo] = {}
        self._channel_topic: dict[int, str] = {}
        for cid, ch in summary.channels.items():
            schema = summary.schemas.get(ch.schema_id)
            if ch.message_encoding != "cdr" or schema is None or schema.encoding != "ros2msg":
                self._file.close()
                raise BagError(
                    f"{self.mcap_path}: channel {ch.topic} is not cdr/ros2msg "
                    f"({ch.message_encoding!r}); not a rosbag2 file"
                )
            qos_text = ch.metadata.get("offered_qos_profiles", "")
            try:
                qos = yaml.safe_load(qos_text) if qos_text else []
            except yaml.YAMLError:
                qos = []
            self.topics[ch.topic] = TopicInfo(
                name=ch.topic,
                type=schema.name,
                message_count=int(counts.get(cid, 0)),
                offered_qos_profiles=tuple(q for q in (qos or []) if isinstance(q, dict)),
                type_description_hash=ch.metadata.get("topic_type_hash", ""),
                definition=schema.data.decode(errors="replace"),
            )
            self._channel_topic[cid] = ch.topic
        self.message_count = int(stats.message_count) if stats else 0
        self.start_ns = int(stats.message_start_time) if stats else 0
        self.end_ns = int(stats.message_end_time) if stats else 0

    def __enter__(self) -> BagReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the file."""
        self._file.close()

    def metadata_record(self, name: str) -> dict[str, str] | None:
        """An MCAP metadata record by name (e.g. ``"isp_params"``), None if absent."""
        for rec in self._reader.iter_metadata():
            if rec.name == name:
                return dict(rec.metadata)
        return None

    def require(self, topic: str, type_name: str | None = None) -> TopicInfo:
        """The topic's info; BagError if missing or of another type."""
        info = self.topics.get(topic)
        if info is None:
            have = ", ".join(sorted(self.topics)) or "none"
            raise BagError(f"{self.path}: topic {topic} is not in the bag (topics: {have})")
        if type_name is not None:
            pkg, short = _split_type(type_name)
            if info.type != f"{pkg}/msg/{short}":
                raise BagError(
                    f"{self.path}: topic {topic} has type {info.type}, expected {pkg}/msg/{short}"
                )
        return info

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[RawMessage]:
        """Serialized messages in log-time order (optionally only ``topics``)."""
        from mcap.exceptions import McapError

        wanted = None if topics is None else list(topics)
        try:
            for _schema, channel, msg in self._reader.iter_messages(
                topics=wanted, log_time_order=True
            ):
                yield RawMessage(
                    channel.topic, msg.log_time, msg.publish_time, msg.sequence, msg.data
                )
        except (McapError, ValueError, EOFError, zlib.error, AssertionError) as exc:
            raise BagError(
                f"{self.mcap_path}: corrupt data ({type(exc).__name__}); "
                "try `isp_record recover SRC NEW_DIR`"
            ) from None

    def decoded(self, topics: Iterable[str] | None = None) -> Iterator[tuple[str, int, Any]]:
        """``(topic, log_time_ns, message)`` with messages decoded by mcap_ros2.

        Decoded messages have the ROS field names as attributes.
        """
        from mcap.exceptions import McapError
        from mcap_ros2.decoder import DecoderFactory

        factory = DecoderFactory()
        wanted = None if topics is None else list(topics)
        decoders: dict[int, Any] = {}
        try:
            for schema, channel, msg in self._reader.iter_messages(
                topics=wanted, log_time_order=True
            ):
                dec = decoders.get(channel.id)
                if dec is None:
                    dec = factory.decoder_for(channel.message_encoding, schema)
                    if dec is None:
                        raise BagError(f"{self.mcap_path}: {channel.topic} is not cdr/ros2msg")
                    decoders[channel.id] = dec
                yield channel.topic, msg.log_time, dec(msg.data)
        except (McapError, ValueError, EOFError, zlib.error, AssertionError, IndexError) as exc:
            raise BagError(
                f"{self.mcap_path}: cannot decode a message ({type(exc).__name__}); "
                "corrupt data or a wrong message definition"
            ) from None


def bag_info(path: str | os.PathLike[str]) -> str:
    """A text summary like ``ros2 bag info`` (BagError if the bag is unusable)."""
    with BagReader(path) as r:
        dur = (r.end_ns - r.start_ns) * 1e-9
        size = r.mcap_path.stat().st_size
        chunks = r._summary.chunk_indexes
        comp = sorted({c.compression or "none" for c in chunks}) or ["none"]
        lines = [
            f"Files:             {r.mcap_path.name}",
            f"Bag size:          {size / 1e6:.3f} MB",
            "Storage id:        mcap",
            f"Duration:          {dur:.9f}s",
            f"Start:             {r.start_ns * 1e-9:.9f} s",
            f"End:               {r.end_ns * 1e-9:.9f} s",
            f"Messages:          {r.message_count}",
            f"Chunks:            {len(chunks)} ({', '.join(comp)})",
            "Topic information:",
        ]
        for t in sorted(r.topics.values(), key=lambda x: x.name):
            lines.append(
                f"  Topic: {t.name} | Type: {t.type} | Count: {t.message_count} | "
                "Serialization Format: cdr"
            )
    return "\n".join(lines)


# ----------------------------------------------------------------------------- recover
class RecoverResult(NamedTuple):
    """Outcome of :func:`recover`."""

    path: Path
    message_count: int
    chunk_count: int
    skipped_chunks: int
    truncated: bool


def recover(
    src: str | os.PathLike[str],
    dst: str | os.PathLike[str],
    compression: str = "zstd",
) -> RecoverResult:
    """Rewrite the readable part of a damaged bag into a new valid bag.

    Reads ``src`` (a bag directory or an ``.mcap`` file, e.g. one left by a killed
    recorder) record by record, keeps every schema, channel and message of each
    complete chunk whose CRC checks (and loose records outside chunks), stops at the
    first truncated or unreadable record and writes them all, in log-time order,
    into the new bag ``dst`` with a fresh summary and ``metadata.yaml``. ``src`` is
    opened read-only and never modified.

    Parameters
    ----------
    src : path
        Damaged bag directory or MCAP file.
    dst : path
        New bag directory (must not exist).
    compression : {"zstd", "lz4", "none"}

    Returns
    -------
    RecoverResult

    Raises
    ------
    BagError
        If ``src`` is not an MCAP file or holds no complete chunk.
    """
    from mcap.records import Channel, Chunk, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader, breakup_chunk

    src_p = Path(src)
    if src_p.is_dir():
        mcaps = sorted(src_p.glob("*.mcap"))
        if len(mcaps) != 1:
            raise BagError(f"{src_p}: expected one .mcap file in the bag, found {len(mcaps)}")
        mcap_path = mcaps[0]
    elif src_p.is_file():
        mcap_path = src_p
    else:
        raise BagError(f"{src_p}: no such file or directory")
    dst_p = Path(dst)
    if dst_p.exists():
        raise BagError(f"{dst_p}: destination exists; recover writes a new bag")
    if dst_p.resolve() == src_p.resolve() or mcap_path.resolve().parent == dst_p.resolve():
        raise BagError("recover never writes into its input")
    with open(mcap_path, "rb") as f:
        if f.read(8) != _MAGIC:
            raise BagError(f"{mcap_path}: not an MCAP file (bad magic bytes)")
    schemas: dict[int, Any] = {}
    channels: dict[int, Any] = {}
    messages: list[Any] = []
    meta_records: list[Any] = []
    n_chunks = skipped = 0
    truncated = False

    def take(rec: Any) -> None:
        if isinstance(rec, Schema):
            schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            channels[rec.id] = rec
        elif isinstance(rec, Message):
            messages.append(rec)
        elif isinstance(rec, Metadata) and rec.name != "rosbag2":
            meta_records.append(rec)

    with open(mcap_path, "rb") as f:
        reader = StreamReader(f, emit_chunks=True, validate_crcs=False)
        it = iter(reader.records)
        while True:
            try:
                rec = next(it)
            except StopIteration:
                break
            except Exception:
                truncated = True
                break
            if isinstance(rec, Chunk):
                try:
                    inner = breakup_chunk(rec, validate_crc=True)
                except Exception:
                    skipped += 1
                    continue
                n_chunks += 1
                for r in inner:
                    take(r)
            else:
                take(rec)
    usable = [m for m in messages if m.channel_id in channels]
    if not channels or not usable:
        raise BagError(f"{mcap_path}: no complete chunk with messages to recover")
    usable.sort(key=lambda m: m.log_time)
    with BagWriter(dst_p, compression=compression) as w:
        topic_of: dict[int, str] = {}
        for cid, ch in sorted(channels.items()):
            schema = schemas.get(ch.schema_id)
            if schema is None or ch.topic in w.topics:
                continue
            qos_text = ch.metadata.get("offered_qos_profiles", "")
            try:
                qos = yaml.safe_load(qos_text) if qos_text else []
            except yaml.YAMLError:
                qos = []
            w.add_topic(
                ch.topic,
                schema.name,
                [q for q in (qos or []) if isinstance(q, dict)],
                definition=schema.data.decode(errors="replace"),
                type_hash=ch.metadata.get("topic_type_hash", ""),
            )
            topic_of[cid] = ch.topic
        count = 0
        for m in usable:
            topic = topic_of.get(m.channel_id)
            if topic is None:
                continue
            w.write(topic, m.data, m.log_time, m.publish_time, m.sequence)
            count += 1
        for rec in meta_records:
            w.add_metadata(rec.name, rec.metadata)
    return RecoverResult(dst_p, count, n_chunks, skipped, truncated)
