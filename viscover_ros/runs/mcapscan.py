"""Reading an MCAP file that may be cut or damaged anywhere, keeping every intact chunk.

The file is read record by record from its start, each record parsed with mcap's record
classes and required to fill its stated length exactly (a length that points elsewhere would
otherwise jump over chunks). A chunk is kept when it parses whole, its CRC matches (a chunk
written with CRC 0, "not computed", as rosbags writes them, is taken on its structure alone)
and its records decompress and parse. Where a record cannot be read (bytes flipped or zeroed,
a length running past the end of the file) the reader resynchronises: it looks forward for the
next chunk, an opcode 0x06 followed by a length that fits in the file, a compression it knows
and a data length that agrees with both, which then passes the same checks, and goes on from
there; so a damaged region costs only the chunks it touches. A record that runs past the end
with no chunk after it is where the file was cut.

Schemas and channels are kept wherever they are read: inside chunks (where rosbags writes
them as topics appear) and in the summary of a complete file, which is read first through the
footer when the summary CRC holds, so a channel whose own chunk was lost still names the
messages of later chunks; the summary's chunk indexes say how many chunks the file had. The
data section CRC (DataEnd) covers what chunk CRCs do not, such as the message indexes.
"""

from dataclasses import dataclass, field
from io import BytesIO
import mmap
import os
import zlib

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Message,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.stream_reader import breakup_chunk

from viscover_ros.util.errors import ViscoverError

MAGIC = b'\x89MCAP0\r\n'
RECORD_HEAD = 9  # [bytes] opcode (1) and length (8) of every record
CHUNK_FIXED = 8 + 8 + 8 + 4 + 4 + 8  # [bytes] a chunk's fields besides compression name, data
COMPRESSIONS = (b'', b'zstd', b'lz4')
FOOTER_SIZE = RECORD_HEAD + 8 + 8 + 4  # [bytes]
CRC_BLOCK = 16 << 20  # [bytes] hashed at a time
MAX_RANGES = 3  # skipped byte ranges named in a problem sentence

TOP_LEVEL = {Opcode.HEADER: Header, Opcode.SCHEMA: Schema, Opcode.CHANNEL: Channel,
             Opcode.MESSAGE_INDEX: MessageIndex, Opcode.CHUNK_INDEX: ChunkIndex,
             Opcode.ATTACHMENT: Attachment, Opcode.ATTACHMENT_INDEX: AttachmentIndex,
             Opcode.METADATA: Metadata, Opcode.METADATA_INDEX: MetadataIndex,
             Opcode.STATISTICS: Statistics, Opcode.SUMMARY_OFFSET: SummaryOffset,
             Opcode.DATA_END: DataEnd, Opcode.FOOTER: Footer}


class NotMcapError(ViscoverError):
    """A file is not MCAP at all (no magic, no chunk anywhere)."""


class _Unreadable(Exception):
    """The bytes at a position are not a sound record."""


class _PastEnd(_Unreadable):
    """A record runs past the end of the file."""


class _BadChunk(_Unreadable):
    """A chunk record is whole but its CRC fails or its records do not decompress or parse."""


@dataclass
class Scan:
    """What read_stream found in an MCAP file (offsets and sizes in bytes)."""

    size: int
    channels: dict = field(default_factory=dict)  # {id: (topic, type, offered QoS YAML or '')}
    messages: list = field(default_factory=list)  # [(channel id, log time [ns], data bytes)]
    chunks: int = 0  # chunks kept
    chunk_ranges: list = field(default_factory=list)  # [(start, end)] of the chunks kept
    failed: int = 0  # chunk records found whole whose CRC or contents fail
    indexed: int | None = None  # chunks the summary lists (None: no readable summary)
    unchecked: int = 0  # chunks kept that carry no CRC (written as 0)
    skipped: list = field(default_factory=list)  # [(start, end)] unreadable, resynced after
    cut_at: int | None = None  # where the file ends mid-record (no chunk after it)
    end: int = 0  # the offset after the last record read whole
    footer: bool = False  # read to the footer and the closing magic
    ends_with_footer: bool = False  # the file's last bytes are a footer and the magic
    data_crc_failed: bool = False
    summary_crc_failed: bool = False
    orphans: int = 0  # messages whose channel was defined only in what was lost

    @property
    def dropped(self):
        """Return how many chunks were lost: the summary's count less those kept when it is
        readable, else those found whole that failed their checks."""
        if self.indexed is not None:
            return max(self.indexed - self.chunks, self.failed)
        return self.failed

    @property
    def damaged(self):
        """Return True when something before the end was unreadable (not only a cut)."""
        return bool(self.skipped or self.dropped or self.data_crc_failed
                    or self.summary_crc_failed)

    @property
    def complete(self):
        """Return True when the whole file was read to its closing magic and every check
        held."""
        return self.footer and self.cut_at is None and not self.damaged

    def problem(self, count=True):
        """Return what is wrong in a few words ('' when complete); ``count``: say how many
        chunks were damaged."""
        parts = []
        if self.dropped and count:
            parts.append(f'{self.dropped} of {self.chunks + self.dropped} chunks damaged')
        if self.skipped:
            ranges = ', '.join(f'{a}-{b}' for a, b in self.skipped[:MAX_RANGES])
            more = len(self.skipped) - MAX_RANGES
            parts.append(f'bytes {ranges}{f" and {more} more ranges" if more > 0 else ""} '
                         f'unreadable')
        if self.data_crc_failed:
            parts.append('its data section fails its CRC')
        if self.summary_crc_failed:
            parts.append('its summary fails its CRC')
        if self.cut_at is not None:
            parts.append(f'cut at byte {self.cut_at} of {self.size}')
        elif not self.footer and not self.skipped:
            parts.append(f'no footer (it ends at byte {self.size})')
        return '; '.join(parts)


def _u(data, pos, n):
    return int.from_bytes(data[pos:pos + n], 'little')


def _record(data, pos, size):
    """Return (opcode, body bytes, end) of the record at ``pos``."""
    if pos + RECORD_HEAD > size:
        raise _PastEnd
    length = _u(data, pos + 1, 8)
    end = pos + RECORD_HEAD + length
    if end > size:
        raise _PastEnd
    return data[pos], data[pos + RECORD_HEAD:end], end


def _parse(cls, body):
    """Return the record ``cls`` of ``body``, which it must fill exactly."""
    stream = ReadDataStream(BytesIO(body))
    try:
        record = cls.read(stream, len(body)) if cls is Message else cls.read(stream)
    except Exception:  # struct, EOF, UTF-8, ...: not this record
        raise _Unreadable from None
    if stream.count != len(body):
        raise _Unreadable
    return record


def _chunk_shape(data, pos, size):
    """Raise _Unreadable unless a chunk record's fixed fields at ``pos`` agree (cheap)."""
    if data[pos] != Opcode.CHUNK or pos + RECORD_HEAD + CHUNK_FIXED > size:
        raise _Unreadable
    length = _u(data, pos + 1, 8)
    if length < CHUNK_FIXED or pos + RECORD_HEAD + length > size:
        raise _PastEnd if length >= CHUNK_FIXED else _Unreadable
    at = pos + RECORD_HEAD + 8 + 8 + 8 + 4
    name_length = _u(data, at, 4)
    if name_length > 4 or data[at + 4:at + 4 + name_length] not in COMPRESSIONS:
        raise _Unreadable
    if CHUNK_FIXED + name_length + _u(data, at + 4 + name_length, 8) != length:
        raise _Unreadable


def _chunk(body):
    """Return (chunk, its records) of a chunk record's body; raise _BadChunk when its CRC or
    contents fail."""
    chunk = _parse(Chunk, body)
    if not chunk.compression and chunk.uncompressed_size != len(chunk.data):
        raise _BadChunk
    try:
        return chunk, breakup_chunk(chunk, validate_crc=True)
    except Exception:  # CRC, decompression, a record that does not parse
        raise _BadChunk from None


def _next_chunk(data, start, size):
    """Return the offset of the next sound chunk at or after ``start``, or None."""
    pos = start
    while True:
        pos = data.find(b'\x06', pos, size)
        if pos < 0:
            return None
        try:
            _chunk_shape(data, pos, size)
            _chunk(_record(data, pos, size)[1])
            return pos
        except _Unreadable:
            pos += 1


def _crc(data, start, stop):
    crc = 0
    for a in range(start, stop, CRC_BLOCK):
        crc = zlib.crc32(data[a:min(stop, a + CRC_BLOCK)], crc)
    return crc


def _summary(data, size, schemas, channels, scan):
    """Read the summary of a file that ends with a footer into ``schemas`` and ``channels``;
    set scan.indexed (or scan.summary_crc_failed)."""
    footer = size - len(MAGIC) - FOOTER_SIZE
    if footer < len(MAGIC) or data[size - len(MAGIC):size] != MAGIC:
        return
    try:
        opcode, body, _ = _record(data, footer, size)
        if opcode != Opcode.FOOTER:
            return
        record = _parse(Footer, body)
    except _Unreadable:
        return
    scan.ends_with_footer = True
    start = record.summary_start
    if not start:
        return
    if not len(MAGIC) <= start <= footer:
        scan.summary_crc_failed = True
        return
    if record.summary_crc and _crc(data, start, footer + FOOTER_SIZE - 4) != record.summary_crc:
        scan.summary_crc_failed = True
        return
    found, indexed = {}, 0
    pos = start
    try:
        while pos < footer:
            opcode, body, pos = _record(data, pos, footer)
            if opcode in (Opcode.SCHEMA, Opcode.CHANNEL):
                record = _parse(TOP_LEVEL[opcode], body)
                found[(opcode, record.id)] = record
            elif opcode == Opcode.CHUNK_INDEX:
                indexed += 1
    except _Unreadable:  # a summary without a CRC, damaged: of no use
        scan.summary_crc_failed = True
        return
    for (opcode, rid), record in found.items():
        (schemas if opcode == Opcode.SCHEMA else channels)[rid] = record
    scan.indexed = indexed


def _scan(data, size, keep):
    """Return the Scan of the bytes ``data`` of a file of ``size`` bytes (its messages when
    ``keep``)."""
    scan = Scan(size)
    schemas, channels = {}, {}
    _summary(data, size, schemas, channels, scan)
    pos = len(MAGIC)
    if data[:min(size, len(MAGIC))] != MAGIC[:min(size, len(MAGIC))]:
        pos = 0
        first = _next_chunk(data, 0, size)
        if first is None:
            raise NotMcapError('not an MCAP file (it does not begin with the MCAP magic bytes '
                               'and holds no chunk)')
        scan.skipped.append((0, first))
        pos = first
    elif size < len(MAGIC):
        scan.cut_at = 0
        return scan
    scan.end = pos
    while pos < size:
        try:
            opcode, body, end = _record(data, pos, size)
            if opcode == Opcode.CHUNK:
                _chunk_shape(data, pos, size)
                try:
                    _, records = _chunk(body)
                except _BadChunk:
                    scan.failed += 1
                    raise
                scan.unchecked += not _u(data, pos + RECORD_HEAD + 24, 4)
                for r in records:
                    if isinstance(r, Schema):
                        schemas[r.id] = r
                    elif isinstance(r, Channel):
                        channels[r.id] = r
                    elif keep and isinstance(r, Message):
                        scan.messages.append((r.channel_id, r.log_time, r.data))
                scan.chunks += 1
                scan.chunk_ranges.append((pos, end))
            elif opcode in TOP_LEVEL:
                record = _parse(TOP_LEVEL[opcode], body)
                if isinstance(record, Schema):
                    schemas.setdefault(record.id, record)
                elif isinstance(record, Channel):
                    channels.setdefault(record.id, record)
                elif isinstance(record, DataEnd):
                    scan.data_crc_failed = bool(
                        not scan.skipped and not scan.failed and record.data_section_crc
                        and _crc(data, 0, pos) != record.data_section_crc)
                elif isinstance(record, Footer):
                    tail = data[end:size]
                    if tail != MAGIC:
                        raise _PastEnd if MAGIC.startswith(tail) else _Unreadable
                    scan.footer = True
                    scan.end = size
                    break
            else:
                raise _Unreadable
        except _Unreadable as exc:
            after = _next_chunk(data, pos + 1, size)
            if after is None and isinstance(exc, _PastEnd) and not scan.ends_with_footer:
                scan.cut_at = pos  # a file with its footer was not cut: a length is damaged
                break
            scan.skipped.append((pos, size if after is None else after))
            if after is None:
                break
            pos = after
            continue
        pos = scan.end = end
    for cid, c in channels.items():
        schema = schemas.get(c.schema_id)
        scan.channels[cid] = (c.topic, schema.name if schema else '',
                              c.metadata.get('offered_qos_profiles', ''))
    known = [m for m in scan.messages if m[0] in scan.channels]
    scan.orphans = len(scan.messages) - len(known)
    scan.messages = known
    return scan


def read_stream(path, messages=True):
    """Read an MCAP file that may be cut or damaged anywhere; return its Scan (without its
    messages unless ``messages``: a check need not hold the whole file in memory).

    Raises NotMcapError (naming the file) when it is not MCAP at all, OSError when it cannot
    be read.
    """
    with open(path, 'rb') as f:
        size = os.fstat(f.fileno()).st_size
        if not size:
            scan = Scan(0)
            scan.cut_at = 0
            return scan
        with mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as data:
            try:
                return _scan(data, size, messages)
            except NotMcapError as exc:
                raise NotMcapError(f'{path}: {exc}') from None
