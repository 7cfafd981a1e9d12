"""rosbag2-compatible (Jazzy, metadata version 9) bag writer on the ``mcap`` package (pure).

Layout and records, as rosbag2's MCAP storage plugin writes them:

- ``<bag>/<bag>_0.mcap``: MCAP with profile ``ros2``; one schema per message type (encoding
  ``ros2msg``, text from :func:`msgdefs.message_definition`); one channel per topic with message
  encoding ``cdr`` and metadata ``offered_qos_profiles`` (YAML string) and ``topic_type_hash``
  (RIHS01); messages with ``log_time`` = receive time and ``publish_time`` = send time, in ns;
  at close a metadata record ``rosbag2`` holding ``serialized_metadata`` (the bag metadata YAML).
- ``<bag>/metadata.yaml``: written at close (see :mod:`metadata`).

Crash safety: messages are grouped in uncompressed chunks that :meth:`BagWriter.flush` closes
and hands to the OS (``mcap.Writer.flush``). Call it on a short timer: after a SIGKILL every
chunk flushed before it is on disk (page cache survives the process) and ``wip-bag recover``
rebuilds the summary. A chunk also closes by itself once it exceeds ``chunk_size``.

The MCAP file is written unbuffered (:class:`_BagFile`: every record group the ``mcap`` writer
emits goes to the OS in one ``os.write`` loop), so after :meth:`BagWriter.flush` nothing sits
in a Python buffer, and the writer knows the offset of the last complete record group.

Write failures (disk full, I/O error): the first ``OSError`` while writing turns into a
:class:`BagWriteError` (a :class:`BagError` naming the errno, e.g. ``ENOSPC``, and the file).
The writer then cuts the file back to the end of the last complete record group (which frees
the partial bytes), closes it and refuses further writes: the file is left like the file of a
killed recorder, every chunk flushed before the failure intact, and ``wip-bag recover BAG --out
DIR`` rebuilds it on another disk. :meth:`BagWriter.durable_counts` says what is on disk.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
import errno as errno_names
from importlib.metadata import PackageNotFoundError, version
import os
from pathlib import Path
import shutil
from typing import cast, IO, Self

from mcap.writer import CompressionType, IndexType, Writer

from . import msgdefs
from .metadata import (
    BagError,
    BagMetadata,
    dump_qos_profiles,
    mcap_file_name,
    METADATA_FILE,
    parse_qos_profiles,
    QosProfile,
    SERIALIZATION_FORMAT,
    summarize,
    TopicRecord,
)

PROFILE = 'ros2'
SCHEMA_ENCODING = 'ros2msg'
ROSBAG2_METADATA_RECORD = 'rosbag2'
DEFAULT_CHUNK_SIZE = 4 * 1024 * 1024  # bytes; normally the flush timer closes chunks first
_write_fd = os.write  # the one call that writes bag bytes (tests substitute a failing one)


class BagWriteError(BagError):
    """Writing a bag failed (``OSError`` underneath); the bag is left recoverable.

    Attributes
    ----------
    errno : int or None
        The ``OSError`` errno (``errno.ENOSPC`` for a full disk).
    path : pathlib.Path
        The file being written.
    """

    def __init__(self, path: Path, exc: OSError, what: str) -> None:
        self.errno = exc.errno
        self.path = path
        name = errno_names.errorcode.get(exc.errno or 0, 'EIO')
        reason = exc.strerror or str(exc)
        super().__init__(f'{what} failed: {reason} ({name}) writing {path}')

    @property
    def disk_full(self) -> bool:
        """Whether the device was full (``ENOSPC``, or ``EDQUOT``: quota exceeded)."""
        return self.errno in (errno_names.ENOSPC, errno_names.EDQUOT)


class _BagFile:
    """Unbuffered binary file for the ``mcap`` writer that tracks record-group boundaries.

    ``write`` hands the bytes to the OS at once (retrying short writes); :attr:`good` is the
    offset after the last ``write`` that completed, i.e. the end of a complete record group,
    where :meth:`cut` truncates the file after a failure.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        self.position = 0
        self.good = 0

    def write(self, data: bytes | bytearray | memoryview) -> int:
        view = memoryview(data).cast('B')
        done = 0
        while done < len(view):
            n = _write_fd(self.fd, view[done:])
            done += n
            self.position += n
        self.good = self.position
        return done

    def tell(self) -> int:
        return self.position

    def flush(self) -> None:  # nothing is buffered here
        return None

    def fileno(self) -> int:
        return self.fd

    def cut(self) -> None:
        """Truncate to the last complete record group (best effort: frees the partial bytes)."""
        try:
            os.ftruncate(self.fd, self.good)
        except OSError:
            pass
        self.position = self.good

    def close(self) -> None:
        if self.fd >= 0:
            fd, self.fd = self.fd, -1
            os.close(fd)


def package_version() -> str:
    """Installed version of wip_control (``'unknown'`` when run from a bare source tree)."""
    try:
        return version('wip_control')
    except PackageNotFoundError:
        return 'unknown'


def library_string() -> str:
    """MCAP header ``library``: names this writer and the mcap package under it."""
    try:
        mcap_version = version('mcap')
    except PackageNotFoundError:
        mcap_version = 'unknown'
    return f'wip_control-bag/{package_version()} (mcap-python/{mcap_version})'


@dataclass
class _Topic:
    name: str
    type: str
    channel_id: int
    offered_qos: tuple[QosProfile, ...]
    type_hash: str
    count: int = 0


class BagWriter:
    """Writes one bag directory.

    Parameters
    ----------
    path
        Bag directory to create. It must not exist, or be empty if ``exist_ok``.
    custom_data
        String key/values for ``metadata.yaml`` ``custom_data`` (rosbag2's user metadata).
    chunk_size
        Bytes after which a chunk closes even without :meth:`flush`.
    mcap_name
        File name of the MCAP file (default rosbag2's ``<bag name>_0.mcap``).
    exist_ok
        Accept an existing empty directory.

    Examples
    --------
    >>> with BagWriter('runs/demo') as bag:                       # doctest: +SKIP
    ...     cid = bag.add_topic('/wip/cmd_vel', 'geometry_msgs/msg/Twist')
    ...     bag.write(cid, raw_cdr_bytes, log_time_ns=t)
    """

    def __init__(self, path: str | os.PathLike[str], *,
                 custom_data: Mapping[str, str] | None = None,
                 chunk_size: int = DEFAULT_CHUNK_SIZE, mcap_name: str | None = None,
                 exist_ok: bool = False) -> None:
        if chunk_size <= 0:
            raise ValueError(f'chunk_size must be > 0 bytes, got {chunk_size}')
        self.path = Path(path)
        if self.path.exists():
            if not self.path.is_dir():
                raise BagError(f'{self.path} exists and is not a directory')
            if not exist_ok or any(self.path.iterdir()):
                raise BagError(f'bag directory {self.path} already exists; choose another '
                               f'output or remove it')
        self.path.mkdir(parents=True, exist_ok=True)
        for key, value in (custom_data or {}).items():
            _check_str(key, value, 'custom_data')
        self.custom_data: dict[str, str] = dict(custom_data or {})
        self.mcap_name = mcap_name or mcap_file_name(self.path)
        self.mcap_path = self.path / self.mcap_name
        try:
            self._stream = _BagFile(self.mcap_path)
        except FileExistsError:
            raise BagError(f'{self.mcap_path} already exists') from None
        except OSError as exc:
            raise BagWriteError(self.mcap_path, exc, 'creating the bag') from None
        # Chunk CRCs and the data-section CRC: readers detect a corrupted byte (wip-bag info).
        self._mcap = Writer(cast(IO[bytes], self._stream), chunk_size=chunk_size,
                            compression=CompressionType.NONE, index_types=IndexType.ALL,
                            repeat_channels=True, repeat_schemas=True, use_chunking=True,
                            use_statistics=True, use_summary_offsets=True, enable_crcs=True,
                            enable_data_crcs=True)
        self.failed: BagWriteError | None = None
        self._durable: dict[int, int] = {}
        self.closed = False
        self._guard('starting the bag', lambda: self._mcap.start(profile=PROFILE,
                                                                  library=library_string()))
        self._schemas: dict[str, int] = {}
        self._topics: dict[str, _Topic] = {}
        self._by_channel: dict[int, _Topic] = {}
        self._counts: dict[int, int] = {}
        self._start_ns: int | None = None
        self._end_ns: int | None = None
        self._metadata: BagMetadata | None = None

    def _guard(self, what: str, action: Callable[[], object]) -> None:
        """Run a write; an ``OSError`` fails the writer (see the module docstring)."""
        if self.failed is not None:
            raise self.failed
        try:
            action()
        except OSError as exc:
            self._fail(BagWriteError(self.mcap_path, exc, what))
            raise self.failed from None  # type: ignore[misc]

    def _fail(self, error: BagWriteError) -> None:
        self.failed = error
        self._stream.cut()
        self._stream.close()
        self.closed = True
        self._counts = {}

    # -- topics and records ----------------------------------------------------------------
    def add_topic(self, name: str, msg_type: str, *,
                  offered_qos: Sequence[QosProfile] | str = (),
                  type_hash: str | None = None, definition: str | None = None,
                  definition_encoding: str = SCHEMA_ENCODING) -> int:
        """Create the channel of topic ``name`` (and the schema of its type once).

        Parameters
        ----------
        name
            Absolute topic name, e.g. ``'/wip/joint_states'``.
        msg_type
            ``pkg/msg/Type``.
        offered_qos
            The publishers' offered QoS profiles, or their YAML string as found in another bag.
        type_hash
            RIHS01 hash (default: read from the type's ``.json`` in the ament index).
        definition
            Schema text (default: built from the ``.msg`` files like rosbag2).
        definition_encoding
            Schema encoding of ``definition`` (``ros2msg``).

        Returns
        -------
        int
            Channel id for :meth:`write`.
        """
        self._check_open()
        if not name.startswith('/'):
            raise BagError(f'topic name must be absolute, got {name!r}')
        if name in self._topics:
            raise BagError(f'topic {name} already added')
        msgdefs.parse_type_name(msg_type)
        if isinstance(offered_qos, str):
            qos_text = offered_qos
            profiles = tuple(parse_qos_profiles(offered_qos))
        else:
            profiles = tuple(offered_qos)
            qos_text = dump_qos_profiles(profiles)
        if type_hash is None:
            type_hash = msgdefs.type_description_hash(msg_type)
        schema_id = self._schemas.get(msg_type)
        if schema_id is None:
            text = definition if definition is not None else msgdefs.message_definition(msg_type)
            schema_id = self._mcap.register_schema(name=msg_type, encoding=definition_encoding,
                                                   data=text.encode('utf-8'))
            self._schemas[msg_type] = schema_id
        channel_id = self._mcap.register_channel(
            topic=name, message_encoding=SERIALIZATION_FORMAT, schema_id=schema_id,
            metadata={'offered_qos_profiles': qos_text, 'topic_type_hash': type_hash})
        topic = _Topic(name, msg_type, channel_id, profiles, type_hash)
        self._topics[name] = topic
        self._by_channel[channel_id] = topic
        self._counts[channel_id] = 0
        return channel_id

    def write(self, channel_id: int, data: bytes, log_time_ns: int, publish_time_ns: int = 0,
              sequence: int = 0) -> None:
        """Append one serialized (CDR) message.

        Parameters
        ----------
        channel_id
            From :meth:`add_topic`.
        data
            The message bytes exactly as received (``raw=True`` subscription).
        log_time_ns
            Receive time [ns] on the recording's clock (ROS time).
        publish_time_ns
            Send time [ns] (the DDS source timestamp), 0 if unknown.
        sequence
            Publisher sequence number modulo 2**32, 0 if unknown.
        """
        counts = self._counts
        if channel_id not in counts:
            if self.failed is not None:
                raise self.failed
            raise BagError(f'unknown channel id {channel_id}' if not self.closed
                           else f'bag {self.path} is closed')
        if log_time_ns < 0 or publish_time_ns < 0:
            raise BagError(f'negative timestamp (log {log_time_ns}, publish {publish_time_ns})')
        try:  # writes only when a chunk outgrows chunk_size
            self._mcap.add_message(channel_id, log_time_ns, data, publish_time_ns,
                                   sequence & 0xFFFFFFFF)
        except OSError as exc:
            self._fail(BagWriteError(self.mcap_path, exc, 'writing a chunk'))
            raise self.failed from None  # type: ignore[misc]
        counts[channel_id] += 1
        if self._start_ns is None or log_time_ns < self._start_ns:
            self._start_ns = log_time_ns
        if self._end_ns is None or log_time_ns > self._end_ns:
            self._end_ns = log_time_ns

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Write an MCAP metadata record now (e.g. the run parameters at the start)."""
        self._check_open()
        for key, value in data.items():
            _check_str(key, value, f'metadata record {name!r}')
        self._guard(f'writing metadata record {name!r}',
                    lambda: self._mcap.add_metadata(name, dict(data)))

    def flush(self) -> None:
        """Close the current chunk and hand everything written so far to the OS.

        Raises
        ------
        BagWriteError
            If the OS refuses the bytes (disk full...): the writer is failed and closed.
        """
        self._check_open()
        self._guard('flushing a chunk', self._mcap.flush)
        self._durable = dict(self._counts)

    # -- state -------------------------------------------------------------------------------
    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return sum(self._counts.values())

    def counts(self) -> dict[str, int]:
        """Messages written so far per topic."""
        return {t.name: self._counts[t.channel_id] for t in self._topics.values()}

    def durable_counts(self) -> dict[str, int]:
        """Messages per topic handed to the OS by the last successful :meth:`flush` (what a
        killed process or a failed write leaves on disk; all of them once closed)."""
        if self._metadata is not None:
            return {t.name: t.message_count for t in self._metadata.topics}
        return {t.name: self._durable.get(t.channel_id, 0) for t in self._topics.values()}

    def topic_records(self) -> list[TopicRecord]:
        """Topics with their counts, in creation order (the metadata.yaml entries)."""
        return [TopicRecord(t.name, t.type, self._counts[t.channel_id], t.offered_qos,
                            t.type_hash) for t in self._topics.values()]

    def metadata(self) -> BagMetadata:
        """Bag metadata as it stands now (final after :meth:`close`)."""
        if self._metadata is not None:
            return self._metadata
        return summarize(self.topic_records(), relative_file_paths=[self.mcap_name],
                         start_ns=self._start_ns, end_ns=self._end_ns,
                         custom_data=self.custom_data)

    def close(self) -> BagMetadata:
        """Write the ``rosbag2`` metadata record, the MCAP summary and ``metadata.yaml``.

        Idempotent; returns the final metadata. After a write failure it raises that
        :class:`BagWriteError` again (the file stays as cut, for ``wip-bag recover``).
        """
        if self.failed is not None:
            raise self.failed
        if self.closed:
            assert self._metadata is not None
            return self._metadata
        meta = self.metadata()

        def finish() -> None:
            self._mcap.add_metadata(ROSBAG2_METADATA_RECORD,
                                    {'serialized_metadata': meta.dumps_info()})
            self._mcap.finish()
            os.fsync(self._stream.fileno())

        self._guard('closing the bag', finish)
        self._stream.close()
        self.closed = True
        self._metadata = meta
        self._counts = {}
        try:
            meta.save(self.path)
        except OSError as exc:
            self.failed = BagWriteError(self.path / METADATA_FILE, exc, 'writing metadata.yaml')
            raise self.failed from None
        return meta

    def abandon(self) -> None:
        """Delete the bag directory (for a writer that must not leave a partial bag)."""
        if not self.closed:
            self._stream.close()
            self.closed = True
            self._counts = {}
        shutil.rmtree(self.path)

    def _check_open(self) -> None:
        if self.failed is not None:
            raise self.failed
        if self.closed:
            raise BagError(f'bag {self.path} is closed')

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        state = 'closed' if self.closed else 'open'
        return f'BagWriter({str(self.path)!r}, {state}, {self.message_count} messages)'


def _check_str(key: object, value: object, where: str) -> None:
    if not isinstance(key, str) or not isinstance(value, str):
        raise BagError(f'{where}: keys and values must be str, got {key!r}: {value!r}')


__all__ = ['METADATA_FILE', 'PROFILE', 'SCHEMA_ENCODING', 'BagWriteError', 'BagWriter',
           'library_string',
           'package_version']
