"""The storage files of a bag (MCAP, SQLite) as a recording that may be killed at any moment (pure core).

rosbags' storage writers keep everything in memory until ``close()``: the MCAP file is a header and
nothing else until then, the SQLite database one open transaction. The writers here add ``sync()``,
after which the file on disk is complete and readable by any reader:

- MCAP: the pending chunk goes to the file, then the 'rosbag2' metadata record, DataEnd, the summary
  and the footer. The next sync truncates the file back to the end of the last chunk (so no stale
  bytes stay behind) and appends the new chunk and a new tail.
- SQLite: the open transaction is committed (rollback journal, so readers that ignore a WAL, like
  rosbags' immutable open, see every committed row).

A kill during a sync can still leave a torn MCAP tail or a hot SQLite journal; ``repair_storage``
mends both (MCAP: cut at the last whole record, then DataEnd and a footer without summary, which
readers answer by scanning; SQLite: its own journal rollback on a normal open).

Jazzy's rosbag2 also stores the RIHS01 type hash with each MCAP channel ('topic_type_hash') and the
ROS distribution in the SQLite schema table; these writers do the same.
"""

from __future__ import annotations

import os
import sqlite3
import struct
from io import BytesIO
from pathlib import Path

from rosbags.interfaces import Connection
from rosbags.rosbag2.enums import CompressionMode
from rosbags.rosbag2.storage_mcap import Channel, McapWriter, write_channel, write_record, write_string
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer

ROS_DISTRO = 'jazzy'  # the distribution whose message definitions and type hashes the bags carry
MCAP_MAGIC = b'\x89MCAP0\r\n'
SQLITE_MAGIC = b'SQLite format 3\x00'
# MCAP opcodes that may stand in the data section before DataEnd (0x0F)
_DATA_RECORDS = frozenset({0x03, 0x04, 0x05, 0x06, 0x07, 0x09, 0x0A, 0x0C})
_DATA_END, _FOOTER = 0x0F, 0x02


class _KeepOpen:
    """A file whose close() is a no-op: rosbags' McapWriter.close() writes the tail, then closes."""

    def __init__(self, raw) -> None:
        self._raw = raw

    def __getattr__(self, name: str):
        return getattr(self._raw, name)

    def close(self) -> None:
        pass


def _sync_to_disk(bio) -> None:
    bio.flush()
    os.fsync(bio.fileno())  # power loss, not only a killed process


class McapStorage(McapWriter):
    """rosbags' MCAP writer, complete on disk after every sync()."""

    def __init__(self, path: Path, compression: CompressionMode) -> None:
        super().__init__(path, compression)
        self._data_end = self.bio.tell()  # end of the last chunk on disk; the tail follows it
        self.tail_missing = False  # a full chunk went over the tail between syncs: sync now

    def close_chunk(self) -> None:
        """The chunk goes where the last one ended (rosbags also calls this when a chunk is full)."""
        self.bio.truncate(self._data_end)
        self.bio.seek(self._data_end)
        super().close_chunk()
        self._data_end = self.bio.tell()
        self.tail_missing = True

    def add_connection(self, connection: Connection, offered_qos_profiles: str) -> None:
        """The channel with the metadata Jazzy's rosbag2 writes: QoS profiles and the type hash."""
        metadata = BytesIO()
        for key, value in (('offered_qos_profiles', offered_qos_profiles),
                           ('topic_type_hash', connection.digest)):
            write_string(metadata, key)
            write_string(metadata, value)
        self.channels.append(Channel(connection.id, connection.msgtype, connection.topic,
                                     connection.ext.serialization_format, metadata.getvalue()))
        self.channel_stats[connection.id] = 0
        write_channel(self.chunk.bio, self.channels[-1], self.schemas)

    def sync(self, metadata: str) -> None:
        """Write the pending chunk and a complete tail (summary, footer) and flush them to disk."""
        self.bio.truncate(self._data_end)  # the previous tail goes; a torn write leaves no stale bytes
        self.bio.seek(self._data_end)
        if self.chunk.bio.tell():
            self.close_chunk()
        raw, self.bio = self.bio, _KeepOpen(self.bio)
        try:
            super().close(9, metadata)
        finally:
            self.bio = raw
        _sync_to_disk(self.bio)
        self.tail_missing = False

    def close(self, version: int, metadata: str) -> None:
        self.sync(metadata)
        self.bio.close()


class Sqlite3Storage(Sqlite3Writer):
    """rosbags' SQLite writer, committed at every sync(), usable from the thread that holds the lock."""

    SQLITE_SCHEMA = Sqlite3Writer.SQLITE_SCHEMA.replace("'rosbags'", f"'{ROS_DISTRO}'")
    tail_missing = False

    def __init__(self, path: Path, compression: CompressionMode) -> None:
        if compression != CompressionMode.NONE:
            raise ValueError('the sqlite3 storage is written uncompressed')
        self.path = path / f'{path.name}.db3'
        # The BagWriter's lock serialises every use; the recorder writes from its spin thread.
        self.conn = sqlite3.connect(f'file:{self.path}', uri=True, check_same_thread=False)
        self.conn.executescript(self.SQLITE_SCHEMA)
        self.cursor = self.conn.cursor()

    def sync(self, metadata: str) -> None:
        self.cursor.execute('DELETE FROM metadata')
        self.cursor.execute('INSERT INTO metadata(metadata_version, metadata) VALUES(?, ?)', (9, metadata))
        self.conn.commit()

    def close(self, version: int, metadata: str) -> None:
        self.sync(metadata)
        self.conn.execute('PRAGMA optimize')
        self.conn.close()


def storage_kind(path: Path) -> str | None:
    """'mcap' or 'sqlite3' from a storage file's first bytes (None: neither, or unreadable)."""
    try:
        with path.open('rb') as handle:
            head = handle.read(16)
    except OSError:
        return None
    if head.startswith(MCAP_MAGIC):
        return 'mcap'
    if head.startswith(SQLITE_MAGIC):
        return 'sqlite3'
    return None


def _has_footer(handle) -> bool:
    size = handle.seek(0, os.SEEK_END)
    if size < len(MCAP_MAGIC) + 37:
        return False
    handle.seek(size - 37)
    tail = handle.read(37)
    return tail.endswith(MCAP_MAGIC) and tail[0] == _FOOTER and tail[1:9] == struct.pack('<Q', 20)


def _end_of_whole_records(handle) -> int:
    """Offset after the last whole data-section record (a record that runs past the end is torn)."""
    size = handle.seek(0, os.SEEK_END)
    position = end = len(MCAP_MAGIC)
    while position + 9 <= size:
        handle.seek(position)
        opcode, length = struct.unpack('<BQ', handle.read(9))
        record_end = position + 9 + length
        if record_end > size:
            break
        header = opcode == 0x01 and position == len(MCAP_MAGIC)
        if not header and opcode not in _DATA_RECORDS:
            break  # DataEnd, the summary, or garbage: the data section ends here
        end = position = record_end
    return end


def _record(body: bytes) -> BytesIO:
    record = BytesIO()  # write_record takes the length from the position
    record.write(body)
    return record


def repair_mcap(path: Path) -> bool:
    """Give an MCAP file without a valid footer (a killed recording) one; True when it was mended."""
    with path.open('rb') as handle:  # a finished bag may be read-only: only look at it
        if handle.read(len(MCAP_MAGIC)) != MCAP_MAGIC or _has_footer(handle):
            return False
    with path.open('r+b') as handle:
        end = _end_of_whole_records(handle)
        tail = BytesIO()
        write_record(tail, _DATA_END, _record(struct.pack('<I', 0)))  # no data section CRC
        # footer: no summary (readers scan the data section), no CRC
        write_record(tail, _FOOTER, _record(struct.pack('<QQI', 0, 0, 0)))
        tail.write(MCAP_MAGIC)
        handle.truncate(end)
        handle.seek(end)
        handle.write(tail.getvalue())
        _sync_to_disk(handle)
    return True


def repair_sqlite3(path: Path) -> bool:
    """Roll back the hot journal a killed writer left (SQLite does that on a normal open)."""
    journal = path.with_name(path.name + '-journal')
    if not journal.exists():
        return False
    connection = sqlite3.connect(f'file:{path}', uri=True)
    try:
        connection.execute('SELECT count(*) FROM sqlite_master').fetchone()
    finally:
        connection.close()
    return not journal.exists() or journal.stat().st_size == 0
