"""Writing rosbag2 (MCAP) folders whose every part can be checked.

rosbags' MCAP writer puts 0, MCAP's "not computed", in all three CRC fields: each chunk's
uncompressed_crc, the data section CRC in the DataEnd record and the summary CRC in the footer,
so no reader can tell a damaged bag from a sound one. ``Writer`` is rosbags' Writer with an MCAP
storage that fills them in: a chunk's CRC32 (of its uncompressed records) is written into its
record as soon as rosbags has written the chunk, at the place the MCAP specification fixes for
it; the two section CRCs once the file is closed, reading it back once. Everything else is
rosbags' own writing, so the folder is what ros2 bag, Foxglove and rosbags read as before.

This reaches into rosbags' MCAP storage writer (``bio``, ``chunk.bio``, ``close_chunk``), in
this module only, for the rosbags versions in CHECKED_ROSBAGS; with any other the plain storage
is used and its bags are read as before, unchecked (runs.mcapscan takes CRC 0 as "not
computed").
"""

from importlib.metadata import version
import os
import zlib

from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as RosbagsWriter
from rosbags.rosbag2.storage_mcap import McapWriter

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
    """rosbags' MCAP storage writer, with the chunk and section CRCs written."""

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
    """rosbags' rosbag2 Writer whose MCAP files carry their CRCs (see the module docstring)."""

    STORAGE_PLUGINS = {**RosbagsWriter.STORAGE_PLUGINS,
                       **({StoragePlugin.MCAP: CheckedMcapWriter} if checked() else {})}


def mcap_writer(path):
    """Return an unopened Writer of a rosbag2 folder ``path`` (must not exist), MCAP storage,
    metadata version 9."""
    return Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
