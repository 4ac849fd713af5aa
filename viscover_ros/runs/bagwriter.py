"""Writing rosbag2 (MCAP) folders whose every part can be checked.

rosbags' MCAP writer puts 0, MCAP's "not computed", in all three CRC fields: each chunk's
uncompressed_crc, the data section CRC in the DataEnd record and the summary CRC in the footer,
so no reader can tell a damaged bag from a sound one. ``Writer`` is rosbags' Writer with an MCAP
storage that fills them in: a chunk's CRC32 (of its uncompressed records) is written into its
record as soon as rosbags has written the chunk, at the place the MCAP specification fixes for
it; the two section CRCs once the file is closed, reading it back once. Everything else is
rosbags' own writing, so the folder is what ros2 bag, Foxglove and rosbags read as before.

A write that fails (a full disk) need not cost the bag: ``Writer.commit`` puts every complete
chunk on disk and remembers the point, and ``Writer.close_committed`` cuts the file back there
and closes it properly (summary, CRCs, metadata.yaml), so the bag reads, up to its last commit.

This reaches into rosbags' MCAP storage writer (``bio``, ``chunk``, ``chunks``,
``channel_stats``, the message times, ``close_chunk``) and Writer (``counts``, the timestamps), in
this module only, for the rosbags versions in CHECKED_ROSBAGS; with any other the plain storage
is used and its bags are read as before, unchecked (runs.mcapscan takes CRC 0 as "not
computed").
"""

from collections import defaultdict
import contextlib
from importlib.metadata import version
from io import BytesIO
import os
import zlib

from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as RosbagsWriter
from rosbags.rosbag2.storage_mcap import McapWriter, PendingChunk

CHECKED_ROSBAGS = ('0.11.',)  # version prefixes whose McapWriter internals are as used here
CHUNK_CRC_AT = 1 + 8 + 8 + 8 + 8  # [bytes] opcode, length, start, end, size, then the CRC
FOOTER_SIZE = 1 + 8 + 8 + 8 + 4  # [bytes] opcode, length, summary start, summary offsets, CRC
DATA_END_SIZE = 1 + 8 + 4  # [bytes] opcode, length, data section CRC
MAGIC_SIZE = 8  # [bytes]
BLOCK = 1 << 20  # [bytes] read at a time when the section CRCs are computed


def _u32(value):
    return value.to_bytes(4, 'little')


def _crc(f, start, stop):
    """Return the CRC32 of bytes [start, stop) of an open file."""
    crc = 0
    f.seek(start)
    while start < stop:
        block = f.read(min(BLOCK, stop - start))
        if not block:
            raise OSError(f'{f.name}: ended at byte {start} while its CRC was computed')
        crc = zlib.crc32(block, crc)
        start += len(block)
    return crc


def write_section_crcs(path):
    """Fill in the data section and summary CRCs of a closed MCAP file written by rosbags.

    The footer (the last FOOTER_SIZE bytes before the closing magic) gives where the summary
    starts; the DataEnd record sits right before it (or before the footer when there is no
    summary), and the data section is every byte before DataEnd.
    """
    with open(path, 'r+b') as f:
        size = os.fstat(f.fileno()).st_size
        footer = size - MAGIC_SIZE - FOOTER_SIZE
        f.seek(footer)
        head = f.read(FOOTER_SIZE)
        if head[0] != 0x02 or int.from_bytes(head[1:9], 'little') != FOOTER_SIZE - 9:
            raise OSError(f'{path}: no MCAP footer where rosbags writes it')
        summary = int.from_bytes(head[9:17], 'little')
        data_end = (summary or footer) - DATA_END_SIZE
        f.seek(data_end)
        if f.read(1) != b'\x0f':
            raise OSError(f'{path}: no MCAP DataEnd record where rosbags writes it')
        data_crc = _crc(f, 0, data_end)
        summary_crc = _crc(f, summary, footer + FOOTER_SIZE - 4) if summary else 0
        f.seek(data_end + 9)
        f.write(_u32(data_crc))
        f.seek(footer + FOOTER_SIZE - 4)
        f.write(_u32(summary_crc))
        f.flush()
        os.fsync(f.fileno())


class CheckedMcapWriter(McapWriter):
    """rosbags' MCAP storage writer, with the chunk and section CRCs written, and a commit
    point to go back to when a write fails (a full disk: see Writer.close_committed)."""

    committed = None  # (file offset, chunks, channel_stats, start, end) at the last commit

    def commit(self):
        """Close the pending chunk, flush and fsync the file; remember this as the point to
        go back to."""
        if self.chunk.bio.tell():
            self.close_chunk()
        self.bio.flush()
        os.fsync(self.bio.fileno())
        self.committed = (self.bio.tell(), len(self.chunks), dict(self.channel_stats),
                          self.message_start_time, self.message_end_time)

    def rollback(self):
        """Go back to the last commit after a failed write: the file cut there, the pending
        chunk and what a failed write left after it dropped; the schemas and channels are
        kept (the summary lists them all)."""
        pos, n, stats, start, end = self.committed
        with contextlib.suppress(OSError):  # its buffer may not fit; its descriptor is closed
            self.bio.close()
        self.bio = self.path.open('r+b')
        self.bio.truncate(pos)
        self.bio.seek(pos)
        del self.chunks[n:]
        self.channel_stats = {cid: stats.get(cid, 0) for cid in self.channel_stats}
        self.message_start_time, self.message_end_time = start, end
        self.chunk = PendingChunk(2**63 - 1, 0, BytesIO(), defaultdict(list))

    def close_chunk(self):
        """Close the pending chunk (rosbags), then write its CRC into its record."""
        crc = zlib.crc32(self.chunk.bio.getbuffer())
        start = self.bio.tell()
        super().close_chunk()
        end = self.bio.tell()
        self.bio.seek(start + CHUNK_CRC_AT)
        self.bio.write(_u32(crc))
        self.bio.seek(end)

    def close(self, version, metadata):
        """Close the file (rosbags), then write its data section and summary CRCs."""
        super().close(version, metadata)
        write_section_crcs(self.path)


def checked():
    """Return True when the installed rosbags is one CheckedMcapWriter was written for."""
    return version('rosbags').startswith(CHECKED_ROSBAGS)


class Writer(RosbagsWriter):
    """rosbags' rosbag2 Writer whose MCAP files carry their CRCs (see the module docstring),
    with commit points: ``commit()`` puts what was written on disk, ``close_committed()``
    closes the bag as it was at the last commit (with its summary and metadata.yaml) after a
    write failed."""

    STORAGE_PLUGINS = {**RosbagsWriter.STORAGE_PLUGINS,
                       **({StoragePlugin.MCAP: CheckedMcapWriter} if checked() else {})}
    _committed = None  # (counts, min_timestamp, max_timestamp) at the last commit

    def open(self):
        super().open()
        self.commit()

    def can_commit(self):
        """Return True when the storage keeps commit points (a checked rosbags version)."""
        return isinstance(self.storage, CheckedMcapWriter)

    def commit(self):
        """Write the pending chunk and put the file on disk (fsync): a later failure goes
        back to here. Without commit points (another rosbags), flush only."""
        if not self.can_commit():
            storage = self.storage  # rosbags' own MCAP writer: close the chunk, flush
            if storage.chunk.bio.tell():
                storage.close_chunk()
            storage.bio.flush()
            os.fsync(storage.bio.fileno())
            return
        self.storage.commit()
        self._committed = (dict(self.counts), self.min_timestamp, self.max_timestamp)

    def committed_messages(self):
        """Return how many messages the last commit holds."""
        return sum(self._committed[0].values()) if self._committed else 0

    def close_committed(self):
        """Close the bag as it was at the last commit (its summary, CRCs and metadata.yaml):
        the messages written since are dropped. For a write that failed; needs the few KiB of
        the summary and metadata (the recorder frees its reserve first)."""
        if not self.can_commit() or self._committed is None:
            raise OSError(f'{self.path}: this rosbags version keeps no commit point')
        counts, self.min_timestamp, self.max_timestamp = self._committed
        self.counts = {cid: counts.get(cid, 0) for cid in self.counts}
        self.storage.rollback()
        self.close()


def mcap_writer(path):
    """Return an unopened Writer of a rosbag2 folder ``path`` (must not exist), MCAP storage,
    metadata version 9."""
    return Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
