"""Checking and repairing the rosbag2 (MCAP) folders viscover records.

A recorder killed with SIGKILL leaves an MCAP file without its summary and footer, and no
metadata.yaml; a copy cut short loses its last bytes; a disk or a transfer can flip or zero
bytes anywhere. ``recover`` reads the file with runs.mcapscan, which keeps every intact chunk
before and after a damaged region (chunk CRCs checked, which runs.bagwriter writes), and writes
a proper rosbag2 folder of those messages with runs.bagwriter (each topic with the QoS profiles
its publishers offered, which the recorder put in its channel's metadata; a channel added
mid-file, as the recorder adds a topic once its publisher appears, is read where it comes).

Nothing recover replaces is lost: the original MCAP file is kept as ``<name>.mcap.truncated``
when it was only cut, ``<name>.mcap.damaged`` when bytes before its end were unreadable
(``.1``, ``.2``, ... when the name is taken), and the repaired file takes its place in one
rename, so running ``recover`` again loses nothing; a metadata.yaml it replaces is kept beside
with the same suffix, or ``.corrupt`` when rosbags could not read it. A bag whose MCAP file is
complete and sound keeps its MCAP file; only a missing or unreadable metadata.yaml is written
again, from the MCAP file. ``info`` reads a bag only once the same checks hold, and says in one
line what is wrong, and with which file, when they do not.
"""

import os
from pathlib import Path

from viscover_ros.runs.mcapscan import NotMcapError, read_stream
from viscover_ros.util import atomic, yamlio
from viscover_ros.util.errors import ViscoverError

KEPT_SUFFIX = '.truncated'  # an original that was cut short
DAMAGED_SUFFIX = '.damaged'  # an original with unreadable bytes before its end
CORRUPT_SUFFIX = '.corrupt'  # a metadata.yaml rosbags cannot read
METADATA = 'metadata.yaml'
ROOT_KEY = 'rosbag2_bagfile_information'

__all__ = ['BagError', 'bag_paths', 'info', 'metadata_problem', 'read_stream', 'recover']


class BagError(ViscoverError):
    """A bag folder cannot be read or repaired."""


def _mcap_files(folder):
    return sorted(f for f in folder.glob('*.mcap') if not f.name.startswith('.') and f.is_file())


def bag_paths(bag, verb='recover'):
    """Return (folder, mcap file) of a bag given as its folder or its .mcap file (any form:
    ``.``, ``bag/``, ``~/runs/x/bag``, ``bag/bag.mcap``)."""
    p = Path(os.path.abspath(os.path.expanduser(str(bag))))
    if p.is_file():
        if p.suffix != '.mcap':
            raise BagError(f'{bag}: not an .mcap file nor a rosbag2 folder')
        return p.parent, p
    if not p.exists():
        raise BagError(f'{bag}: no such bag folder')
    if not p.is_dir():
        raise BagError(f'{bag}: not a bag folder nor an .mcap file')
    files = _mcap_files(p)
    if not files:
        raise BagError(f'{bag}: no .mcap file in the folder')
    if len(files) > 1:
        raise BagError(f'{bag}: holds {len(files)} .mcap files; give the one to {verb}')
    return p, files[0]


def _scan(src, messages=True):
    """Return the Scan of an MCAP file; raise BagError naming it when it cannot be read."""
    try:
        return read_stream(src, messages)
    except NotMcapError as exc:
        raise BagError(str(exc)) from None
    except OSError as exc:
        raise BagError(f'{src}: cannot read it ({exc.strerror or exc})') from None


def metadata_problem(folder):
    """Return one line naming a bag folder's metadata.yaml and what is wrong with it, or None
    when rosbags reads it (call it once the MCAP file is known to be sound: rosbags opens that
    too)."""
    from rosbags.rosbag2 import Reader

    meta = Path(folder) / METADATA
    if not os.path.lexists(meta):
        return f'{meta}: missing'
    try:
        doc = yamlio.load(meta, 'rosbag2 metadata file')
    except yamlio.YamlError as exc:
        return str(exc)
    if not isinstance(doc, dict) or not isinstance(doc.get(ROOT_KEY), dict):
        return f'{meta}: not rosbag2 metadata (no {ROOT_KEY} mapping)'
    try:
        with Reader(Path(folder)):
            return None
    except Exception as exc:  # rosbags raises ReaderError over KeyError, TypeError, ...
        cause = exc.__context__
        if isinstance(cause, KeyError):
            return f'{meta}: lacks the key {cause.args[0]!r}'
        text = ' '.join(str(exc).split())
        if text.startswith('Some database files are missing'):
            names = doc[ROOT_KEY].get('relative_file_paths')
            return f'{meta}: names {names}, not the .mcap file(s) in the folder'
        return f'{meta}: not readable as rosbag2 metadata ({text})'


def _kept_name(src, suffix):
    """Return the first free name among NAME.SUFFIX, NAME.SUFFIX.1, ..."""
    k = 0
    while True:
        kept = src.with_name(src.name + suffix + (f'.{k}' if k else ''))
        if not os.path.lexists(kept):
            return kept
        k += 1


def _keep(src, suffix=KEPT_SUFFIX):
    """Keep the original file under a fresh name (a hard link: ``src`` itself stays until the
    repaired file replaces it in one rename); return that name."""
    while True:
        kept = _kept_name(src, suffix)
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


def _qos(text):
    """Return the offered QoS profiles of a channel's metadata text ([] when unreadable)."""
    from rosbags.rosbag2.metadata import parse_qos

    try:
        return parse_qos(text) if text else []
    except Exception:  # a damaged profile must not stop the recovery
        return []


def _rewrite(scan, work):
    """Write the scan's messages as the rosbag2 folder ``work``/bag; return its folder."""
    from viscover_ros.runs.bagwriter import mcap_writer
    from viscover_ros.runs.typestore import typestore

    store = typestore()
    out = work / 'bag'
    with mcap_writer(out) as writer:
        conns = {cid: writer.add_connection(topic, msgtype, typestore=store,
                                            offered_qos_profiles=_qos(qos))
                 for cid, (topic, msgtype, qos) in sorted(scan.channels.items())}
        for cid, stamp, data in sorted(scan.messages, key=lambda m: m[1]):
            writer.write(conns[cid], stamp, data)
    return out


def _damage_words(scan):
    """Return what recover says of a damaged or cut file's chunks."""
    words = [f'kept {scan.chunks} intact chunks, dropped {scan.dropped}']
    if scan.orphans:
        words.append(f"{scan.orphans} messages lost with their channel's definition")
    problem = scan.problem(count=False)
    return ', '.join(words) + (f' ({problem})' if problem else '')


def recover(bag):
    """Repair a bag folder (see the module docstring); return a report dict with 'line'.

    The report holds messages, topics, chunks (kept), dropped, skipped [(start, end)] byte
    ranges, truncated_at (the end of the last record read whole), size, kept (the original
    MCAP file's new name, None when it was not replaced), metadata_kept (likewise for
    metadata.yaml) and line: one sentence saying what was recovered.
    """
    folder, src = bag_paths(bag)
    size = src.stat().st_size
    scan = _scan(src)
    meta = folder / METADATA
    topics = len({topic for topic, _, _ in scan.channels.values()})
    n = len(scan.messages)
    report = {'messages': n, 'topics': topics, 'chunks': scan.chunks, 'dropped': scan.dropped,
              'skipped': scan.skipped, 'truncated_at': scan.end, 'size': size, 'kept': None,
              'metadata_kept': None}
    problem = metadata_problem(folder) if scan.complete else None
    if scan.complete and problem is None:
        report['line'] = (f'{bag}: {src.name} is complete ({n} messages on {topics} '
                          f'topics); nothing to recover ({scan.chunks} chunks, '
                          f'{scan.chunks - scan.unchecked} of them with a CRC, checked)')
        return report
    if not scan.channels:
        raise BagError(f'{src}: no complete chunk to recover ({scan.problem() or "no channel"}; '
                       f'the first {scan.end} of {size} bytes hold no whole chunk)')
    if meta.is_dir() and not meta.is_symlink():
        raise BagError(f'{meta}: is a folder, not a file; move it away to recover the bag')
    suffix = DAMAGED_SUFFIX if scan.damaged else KEPT_SUFFIX
    with atomic.scratch_folder(f'{src.name}.recover', base=folder) as work:
        out = _rewrite(scan, work)
        text = (out / METADATA).read_text().replace('bag.mcap', src.name)
        if not scan.complete:
            report['kept'] = str(_keep(src, suffix))
            with open(out / 'bag.mcap', 'rb') as f:
                os.fsync(f.fileno())
            os.replace(out / 'bag.mcap', src)  # the original lives on under the kept name
        if os.path.lexists(meta):
            report['metadata_kept'] = str(_keep(meta, CORRUPT_SUFFIX if scan.complete
                                                else suffix))
        atomic.write_text(meta, text)
    if scan.complete and report['metadata_kept']:
        report['line'] = (f'{bag}: {src.name} is complete; rewrote metadata.yaml from it ({n} '
                          f'messages on {topics} topics); the unreadable one ('
                          f'{problem.removeprefix(f"{meta}: ")}) is kept as '
                          f'{Path(report["metadata_kept"]).name}')
    elif scan.complete:
        report['line'] = (f'{bag}: {src.name} is complete; wrote its missing metadata.yaml '
                          f'({n} messages on {topics} topics)')
    elif scan.damaged:
        report['line'] = (f'{bag}: recovered {n} messages on {topics} topics from a damaged '
                          f'{src.name}: {_damage_words(scan)}; the original is kept as '
                          f'{Path(report["kept"]).name}')
    else:
        report['line'] = (f'{bag}: recovered {n} messages on {topics} topics from '
                          f'{scan.chunks} complete chunks (the first {scan.end} of {size} '
                          f'bytes); the original is kept as {Path(report["kept"]).name}')
    return report


def check(bag):
    """Return the path of a bag (folder or .mcap file) whose MCAP files are complete and pass
    every CRC and whose metadata.yaml rosbags reads; raise BagError (one line naming the file
    and what is wrong) otherwise."""
    path = Path(os.path.abspath(os.path.expanduser(str(bag))))
    if path.is_dir():
        files = _mcap_files(path)
        if not files:
            raise BagError(f'{bag}: no .mcap file in the folder')
    else:
        files = [bag_paths(bag, 'read')[1]]
    for src in files:
        scan = _scan(src, messages=False)
        if not scan.complete:
            raise BagError(f'{src}: {scan.problem()}; `viscover bag recover {bag}` rewrites it '
                           f'from its intact chunks')
    if path.is_dir():
        problem = metadata_problem(path)
        if problem:
            raise BagError(f'{problem}; `viscover bag recover {bag}` writes it again from '
                           f'{files[0].name}')
    return path


def info(bag):
    """Return {topic: (type, count)} of a sound bag folder or .mcap file (see check)."""
    from rosbags.highlevel import AnyReader

    from viscover_ros.runs.typestore import typestore

    path = check(bag)
    try:
        with AnyReader([path], default_typestore=typestore()) as reader:
            return {c.topic: (c.msgtype, c.msgcount) for c in reader.connections}
    except Exception as exc:  # rosbags raises several unrelated types
        raise BagError(f'{path}: rosbags cannot read it ({" ".join(str(exc).split())})') from None
