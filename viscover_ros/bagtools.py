"""Reading and repairing the rosbag2 (MCAP) folders viscover records.

A recorder killed with SIGKILL leaves an MCAP file without its summary and footer, and no
metadata.yaml. Its complete chunks are still valid MCAP: ``recover`` reads them in stream order
(mcap's StreamReader) up to the first incomplete record, and writes a proper rosbag2 folder of
those messages with rosbags, keeping the original as ``<name>.mcap.truncated``.
"""

from pathlib import Path
import shutil

from viscover_ros.core import atomic
from viscover_ros.core.errors import ViscoverError


class BagError(ViscoverError):
    """A bag folder cannot be read or repaired."""


def _mcap_file(bag):
    files = sorted(Path(bag).glob('*.mcap'))
    if not files:
        raise BagError(f'{bag}: no .mcap file')
    return files[0]


def read_stream(path):
    """Return (channels {id: (topic, type)}, messages [(channel id, log time, data)], complete
    chunks, bytes up to the last complete record) of an MCAP file that may be truncated."""
    from mcap.stream_reader import breakup_chunk
    from mcap.exceptions import McapError
    from mcap.records import Channel, Chunk, Message, Schema
    from mcap.stream_reader import StreamReader  # noqa: I100

    schemas, channels, messages = {}, {}, []
    chunks = good = 0
    with open(path, 'rb') as f:
        reader = StreamReader(f, emit_chunks=True)
        try:
            for record in reader.records:
                # a chunk arrives only once it has been read whole
                for sub in (breakup_chunk(record) if isinstance(record, Chunk) else [record]):
                    if isinstance(sub, Schema):
                        schemas[sub.id] = sub.name
                    elif isinstance(sub, Channel):
                        channels[sub.id] = (sub.topic, schemas.get(sub.schema_id, ''))
                    elif isinstance(sub, Message):
                        messages.append((sub.channel_id, sub.log_time, sub.data))
                chunks += isinstance(record, Chunk)
                good = f.tell()
        except (McapError, EOFError, ValueError, OSError):
            pass  # the first incomplete record: the end of what can be read
    return channels, messages, chunks, good


def recover(bag):
    """Rewrite a truncated bag folder as a valid rosbag2 folder; return a report dict."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from viscover_ros.nodes.recorder import typestore

    bag = Path(bag)
    src = _mcap_file(bag)
    channels, messages, chunks, good = read_stream(src)
    if not channels:
        raise BagError(f'{src}: no complete chunk to recover')
    size = src.stat().st_size
    kept = src.with_name(src.name + '.truncated')
    tmp = bag.with_name(bag.name + '.recovering')
    if tmp.exists():
        shutil.rmtree(tmp)
    store = typestore()
    with Writer(tmp, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {cid: writer.add_connection(topic, msgtype, typestore=store)
                 for cid, (topic, msgtype) in sorted(channels.items())}
        for cid, stamp, data in sorted(messages, key=lambda m: m[1]):
            writer.write(conns[cid], stamp, data)
    shutil.move(str(src), kept)
    (bag / 'metadata.yaml').unlink(missing_ok=True)
    for item in tmp.iterdir():
        target = bag / (src.name if item.suffix == '.mcap' else item.name)
        shutil.move(str(item), target)
    if (bag / 'metadata.yaml').exists():
        text = (bag / 'metadata.yaml').read_text().replace(f'{tmp.name}.mcap', src.name)
        atomic.write_text(bag / 'metadata.yaml', text)
    tmp.rmdir()
    return {'messages': len(messages), 'chunks': chunks, 'truncated_at': good, 'size': size,
            'kept': str(kept)}


def info(bag):
    """Return {topic: (type, count)} of a bag folder (rosbags)."""
    from rosbags.highlevel import AnyReader

    from viscover_ros.nodes.recorder import typestore

    try:
        with AnyReader([Path(bag)], default_typestore=typestore()) as reader:
            return {c.topic: (c.msgtype, c.msgcount) for c in reader.connections}
    except Exception as exc:  # rosbags raises several unrelated types for a broken bag
        raise BagError(f'{bag}: cannot read ({exc})') from None
