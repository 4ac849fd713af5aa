"""Reading and repairing the rosbag2 (MCAP) folders viscover records.

A recorder killed with SIGKILL leaves an MCAP file without its summary and footer, and no
metadata.yaml; a copy cut short loses its last bytes. Its complete chunks are still valid MCAP:
``recover`` reads them in stream order (mcap's StreamReader, chunk CRCs checked) up to the first
incomplete or damaged record, whatever the cut, and writes a proper rosbag2 folder of those
messages with rosbags (each topic with the QoS profiles its publishers offered, which the
recorder put in its channel's metadata; a channel added mid-file, as the recorder adds a topic
once its publisher appears, is read where it comes). The original file is never changed: it is
kept as ``<name>.mcap.truncated`` (``.truncated.1``, ``.2``, ... when that name is taken), and the
repaired file takes its place in one rename, so running ``recover`` again loses nothing. A bag
whose MCAP file is complete is left as it is (only a missing metadata.yaml is written).
"""

import os
from pathlib import Path

from viscover_ros.util import atomic
from viscover_ros.util.errors import ViscoverError

KEPT_SUFFIX = '.truncated'


class BagError(ViscoverError):
    """A bag folder cannot be read or repaired."""


def bag_paths(bag):
    """Return (folder, mcap file) of a bag given as its folder or its .mcap file (any form:
    ``.``, ``bag/``, ``~/runs/x/bag``, ``bag/bag.mcap``)."""
    p = Path(os.path.abspath(os.path.expanduser(str(bag))))
    if p.is_file():
        if p.suffix != '.mcap':
            raise BagError(f'{bag}: not an .mcap file nor a rosbag2 folder')
        return p.parent, p
    if not p.is_dir():
        raise BagError(f'{bag}: no such bag folder')
    files = sorted(f for f in p.glob('*.mcap') if not f.name.startswith('.') and f.is_file())
    if not files:
        raise BagError(f'{bag}: no .mcap file in the folder')
    if len(files) > 1:
        raise BagError(f'{bag}: holds {len(files)} .mcap files; give the one to recover')
    return p, files[0]


def read_stream(path):
    """Read an MCAP file that may be cut or damaged anywhere.

    Returns (channels {id: (topic, type, offered QoS profiles as YAML text or '')}, messages
    [(channel id, log time, data)], complete chunks, bytes up to the last complete record,
    complete: the whole file read to its end).
    """
    from mcap.records import Channel, Chunk, Message, Schema
    from mcap.stream_reader import breakup_chunk, StreamReader

    schemas, channels, messages = {}, {}, []
    chunks = good = 0
    complete = False
    with open(path, 'rb') as f:
        reader = StreamReader(f, emit_chunks=True, validate_crcs=True)
        try:
            for record in reader.records:
                # a chunk arrives only once it has been read whole (and its CRC checked)
                subs = breakup_chunk(record, validate_crc=True) if isinstance(record, Chunk) \
                    else [record]
                for sub in subs:
                    if isinstance(sub, Schema):
                        schemas[sub.id] = sub.name
                    elif isinstance(sub, Channel):
                        channels[sub.id] = (sub.topic, schemas.get(sub.schema_id, ''),
                                            sub.metadata.get('offered_qos_profiles', ''))
                    elif isinstance(sub, Message):
                        messages.append((sub.channel_id, sub.log_time, sub.data))
                chunks += isinstance(record, Chunk)
                good = f.tell()
            complete = True
        except Exception:  # the cut may fall anywhere: struct, EOF, CRC, ...
            pass  # the first incomplete or damaged record: the end of what can be read
    return channels, messages, chunks, good, complete


def _qos(text):
    """Return the offered QoS profiles of a channel's metadata text ([] when unreadable)."""
    from rosbags.rosbag2.metadata import parse_qos

    try:
        return parse_qos(text) if text else []
    except Exception:  # a damaged profile must not stop the recovery
        return []


def _kept_name(src):
    """Return the first free name among NAME.truncated, NAME.truncated.1, ..."""
    k = 0
    while True:
        kept = src.with_name(src.name + KEPT_SUFFIX + (f'.{k}' if k else ''))
        if not os.path.lexists(kept):
            return kept
        k += 1


def _keep(src):
    """Keep the original file under a fresh name (a hard link: ``src`` itself stays until the
    repaired file replaces it in one rename); return that name."""
    while True:
        kept = _kept_name(src)
        try:
            os.link(src, kept)
            return kept
        except FileExistsError:
            continue  # taken meanwhile: the next number
        except OSError:
            if os.path.lexists(kept):
                continue
            import shutil

            shutil.copy2(src, kept)  # no hard links on this file system
            return kept


def recover(bag):
    """Repair a bag folder (see the module docstring); return a report dict with 'line'.

    The report holds messages, topics, chunks, truncated_at, size, kept (None when nothing was
    changed) and line: one sentence saying what was recovered.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer

    from viscover_ros.runs.typestore import typestore

    folder, src = bag_paths(bag)
    size = src.stat().st_size
    channels, messages, chunks, good, complete = read_stream(src)
    topics = len({topic for topic, _, _ in channels.values()})
    meta = folder / 'metadata.yaml'
    report = {'messages': len(messages), 'topics': topics, 'chunks': chunks,
              'truncated_at': good, 'size': size, 'kept': None}
    if complete and meta.exists():
        report['line'] = (f'{bag}: {src.name} is complete ({len(messages)} messages on {topics} '
                          f'topics); nothing to recover')
        return report
    if not channels:
        raise BagError(f'{src}: no complete chunk to recover (the first {good} of {size} bytes '
                       f'hold no whole chunk)')
    store = typestore()
    with atomic.scratch_folder(f'{src.name}.recover', base=folder) as work:
        out = work / 'bag'
        with Writer(out, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
            conns = {cid: writer.add_connection(topic, msgtype, typestore=store,
                                                offered_qos_profiles=_qos(qos))
                     for cid, (topic, msgtype, qos) in sorted(channels.items())}
            for cid, stamp, data in sorted(messages, key=lambda m: m[1]):
                if cid in conns:
                    writer.write(conns[cid], stamp, data)
        text = (out / 'metadata.yaml').read_text().replace('bag.mcap', src.name)
        if not complete:
            report['kept'] = str(_keep(src))
            with open(out / 'bag.mcap', 'rb') as f:
                os.fsync(f.fileno())
            os.replace(out / 'bag.mcap', src)  # the original lives on under the kept name
        atomic.write_text(meta, text)
    if complete:
        report['line'] = (f'{bag}: {src.name} is complete; wrote its missing metadata.yaml '
                          f'({len(messages)} messages on {topics} topics)')
    else:
        report['line'] = (f'{bag}: recovered {len(messages)} messages on {topics} topics from '
                          f'{chunks} complete chunks (the first {good} of {size} bytes); the '
                          f'original is kept as {Path(report["kept"]).name}')
    return report


def info(bag):
    """Return {topic: (type, count)} of a bag folder (rosbags)."""
    from rosbags.highlevel import AnyReader

    from viscover_ros.runs.typestore import typestore

    path = Path(os.path.abspath(os.path.expanduser(str(bag))))
    if not path.exists():
        raise BagError(f'{bag}: no such bag folder or file')
    try:
        with AnyReader([path], default_typestore=typestore()) as reader:
            return {c.topic: (c.msgtype, c.msgcount) for c in reader.connections}
    except Exception as exc:  # rosbags raises several unrelated types
        raise BagError(f'{bag}: cannot read ({" ".join(str(exc).split())})') from None
