"""Bags that can be checked and repaired: chunk and section CRCs written by the recorder's writer
(runs.bagwriter); `bag recover` keeps every intact chunk before and after flipped bytes, a
zeroed region or a cut; a corrupt metadata.yaml is written again from the MCAP file; `bag info`
refuses a damaged bag in one line naming the file and what is wrong.

The ground truth of every case is read from the undamaged file with mcap's own reader (its chunk
indexes and chunks), never with the code under test, and the repaired bag is read with rosbags.
"""

import numpy as np
import pytest

from helpers import run_cli

CHUNKS = 48
PER_CHUNK = 20  # messages
ZEROED = 64 * 1024  # [bytes]
FLIPPED = 64  # [bytes]


def _write_bag(folder):
    """Write a rosbag2 folder of CHUNKS chunks of PER_CHUNK std_msgs/String on two topics, as
    the recorder writes (runs.bagwriter, a chunk closed by hand as its flush does)."""
    from viscover_ros.runs.bagwriter import mcap_writer
    from viscover_ros.runs.typestore import typestore

    store = typestore()
    String = store.types['std_msgs/msg/String']
    with mcap_writer(folder) as w:
        conns = [w.add_connection(topic, String.__msgtype__, typestore=store)
                 for topic in ('/chatter', '/other')]
        for i in range(CHUNKS * PER_CHUNK):
            data = store.serialize_cdr(String(data=f'{i:06d}' * 50), String.__msgtype__)
            w.write(conns[i % 7 == 0], 10**9 + i, data)
            if i % PER_CHUNK == PER_CHUNK - 1:
                w.storage.close_chunk()
    return folder / 'bag.mcap'


def _truth(path):
    """Return [(start, end, {(topic, log time, data)})] of the file's chunks, read with mcap."""
    import io

    from mcap.data_stream import ReadDataStream
    from mcap.reader import make_reader
    from mcap.records import Chunk, Message
    from mcap.stream_reader import breakup_chunk, get_chunk_data_stream

    data = path.read_bytes()
    with open(path, 'rb') as f:
        summary = make_reader(f, validate_crcs=True).get_summary()
    topics = {cid: c.topic for cid, c in summary.channels.items()}
    out = []
    for index in summary.chunk_indexes:
        start, end = index.chunk_start_offset, index.chunk_start_offset + index.chunk_length
        chunk = Chunk.read(ReadDataStream(io.BytesIO(data[start + 9:end])))
        get_chunk_data_stream(chunk, validate_crc=True)
        msgs = {(topics[r.channel_id], r.log_time, bytes(r.data))
                for r in breakup_chunk(chunk) if isinstance(r, Message)}
        out.append((start, end, msgs))
    return out


def _messages(bag):
    """Return {(topic, log time, data)} of a bag folder, read with rosbags."""
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        return {(c.topic, t, bytes(d)) for c, t, d in reader.messages()}


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    folder = tmp_path_factory.mktemp('damage') / 'bag'
    mcap = _write_bag(folder)
    return folder, mcap.read_bytes(), (folder / 'metadata.yaml').read_bytes(), _truth(mcap)


def _copy(tmp_path, bag, data, name, metadata=True):
    """Return a bag folder holding ``data`` as its MCAP file (and the original metadata.yaml)."""
    copy = tmp_path / name
    copy.mkdir()
    (copy / 'bag.mcap').write_bytes(data)
    if metadata:
        (copy / 'metadata.yaml').write_bytes(bag[2])
    return copy


def _intact(truth, a, b):
    """Return the chunks of ``truth`` that share no byte with [a, b)."""
    return [c for c in truth if c[1] <= a or c[0] >= b]


def _union(chunks):
    return set().union(*(m for _, _, m in chunks))


def test_every_chunk_and_both_sections_carry_a_crc_that_holds(bag):
    """rosbags wrote CRC 0 everywhere; the recorder's writer fills in all three kinds, and
    mcap's own reader checks them (a flipped CRC would fail it)."""
    import io

    from mcap.records import Chunk, DataEnd, Footer
    from mcap.stream_reader import StreamReader

    folder, data, _, truth = bag
    assert len(truth) == CHUNKS
    records = list(StreamReader(io.BytesIO(data), emit_chunks=True, validate_crcs=True).records)
    crcs = [r.uncompressed_crc for r in records if isinstance(r, Chunk)]
    assert len(crcs) == CHUNKS and 0 not in crcs
    assert [r.data_section_crc for r in records if isinstance(r, DataEnd)] != [0]
    assert [r.summary_crc for r in records if isinstance(r, Footer)] != [0]
    assert len(_messages(folder)) == CHUNKS * PER_CHUNK  # rosbags still reads it


@pytest.mark.parametrize('which', [0, 1, CHUNKS // 2, CHUNKS - 1])
def test_flipped_bytes_in_one_chunk_drop_that_chunk_only(tmp_path, bag, which):
    from viscover_ros.runs.bags import BagError, info, recover

    _, data, metadata, truth = bag
    start, end, _ = truth[which]
    at = (start + end) // 2
    damaged = bytearray(data)
    damaged[at:at + FLIPPED] = bytes(x ^ 0xFF for x in damaged[at:at + FLIPPED])
    copy = _copy(tmp_path, bag, bytes(damaged), 'flipped')
    with pytest.raises(BagError) as caught:
        info(copy)
    text = str(caught.value)
    assert '\n' not in text and 'bag.mcap' in text and f'1 of {CHUNKS} chunks damaged' in text
    report = recover(copy)
    assert 'is complete' not in report['line']
    assert f'kept {CHUNKS - 1} intact chunks, dropped 1' in report['line'], report['line']
    assert report['kept'].endswith('bag.mcap.damaged')
    assert (copy / 'bag.mcap.damaged').read_bytes() == bytes(damaged)
    assert (copy / 'metadata.yaml.damaged').read_bytes() == metadata
    assert all(a <= at and at + FLIPPED <= b for a, b in report['skipped'])
    assert _messages(copy) == _union(truth[:which] + truth[which + 1:])
    assert sum(n for _, n in info(copy).values()) == (CHUNKS - 1) * PER_CHUNK
    again = recover(copy)
    assert 'nothing to recover' in again['line'] and again['kept'] is None


@pytest.mark.parametrize('where', ['start', 'first_chunk', 'third', 'half', 'summary'])
def test_a_zeroed_region_keeps_every_intact_chunk_before_and_after_it(tmp_path, bag, where):
    from viscover_ros.runs.bags import recover

    _, data, _, truth = bag
    a = {'start': 0, 'first_chunk': truth[0][0] + 100, 'third': len(data) // 3,
         'half': len(data) // 2 + 17, 'summary': len(data) - ZEROED}[where]
    b = a + ZEROED
    damaged = data[:a] + bytes(ZEROED) + data[b:]
    copy = _copy(tmp_path, bag, damaged, 'zeroed', metadata=False)
    intact = _intact(truth, a, b)
    assert 0 < len(intact) < CHUNKS - 5  # the region really costs chunks
    report = recover(copy)
    assert report['chunks'] == len(intact), report['line']
    assert f'kept {len(intact)} intact chunks' in report['line']
    if where != 'summary':  # the summary's chunk indexes count those lost
        assert report['dropped'] == CHUNKS - len(intact)
    assert _messages(copy) == _union(intact)
    # the bytes skipped hold the zeroed region and no intact chunk
    assert any(s <= max(a, 8) and b <= e for s, e in report['skipped']) or where == 'summary'
    for s, e in report['skipped']:
        assert not [c for c in intact if c[0] < e and s < c[1]]


def test_a_zeroed_region_and_a_cut_after_it(tmp_path, bag):
    from viscover_ros.runs.bags import recover

    _, data, _, truth = bag
    a, cut = truth[5][0] + 3, truth[30][1] + 50
    damaged = data[:a] + bytes(ZEROED) + data[a + ZEROED:cut]
    copy = _copy(tmp_path, bag, damaged, 'both', metadata=False)
    intact = [c for c in _intact(truth, a, a + ZEROED) if c[1] <= cut]
    report = recover(copy)
    assert report['chunks'] == len(intact) and _messages(copy) == _union(intact)
    assert f'cut at byte {truth[30][1]}' in report['line'] or 'cut at byte' in report['line']


def test_every_cut_keeps_every_chunk_wholly_before_it(tmp_path, bag):
    from viscover_ros.runs.bags import BagError, recover

    _, data, _, truth = bag
    rng = np.random.default_rng(7)
    cuts = {c[1] + d for c in truth[::5] for d in (-1, 0, 1)} | {c[0] + 1 for c in truth[::7]}
    cuts |= {int(x) for x in rng.integers(9, len(data), 20)} | {len(data) - 1, len(data) - 8}
    for k, cut in enumerate(sorted(cuts)):
        copy = _copy(tmp_path, bag, data[:cut], f'cut_{k}', metadata=False)
        before = [c for c in truth if c[1] <= cut]
        if not before:
            with pytest.raises(BagError):
                recover(copy)
            continue
        report = recover(copy)
        assert report['chunks'] == len(before), (cut, report['line'])
        assert _messages(copy) == _union(before), cut
        assert (copy / 'bag.mcap.truncated').read_bytes() == data[:cut]


CORRUPT = {
    'not_yaml': b'rosbag2_bagfile_information: [\n  version: 9\n',
    'not_utf8': b'rosbag2_bagfile_information:\n  version: \xff\xfe9\n',
    'empty': b'',
    'a_list': b'- 1\n- 2\n',
    'no_paths': None,  # the original without relative_file_paths
    'half': None,  # the original cut in half
    'other_file': None,  # names a file the folder does not hold
}


def _corrupt(bag, kind):
    text = bag[2]
    if kind == 'no_paths':
        lines = text.decode().splitlines(keepends=True)
        k = next(i for i, line in enumerate(lines) if 'relative_file_paths' in line)
        return ''.join(lines[:k] + lines[k + 2:]).encode()
    if kind == 'half':
        return text[:len(text) // 2]
    if kind == 'other_file':
        return text.replace(b'- bag.mcap', b'- gone.mcap')
    return CORRUPT[kind]


@pytest.mark.parametrize('kind', sorted(CORRUPT))
def test_a_corrupt_metadata_yaml_is_written_again_from_the_mcap_file(tmp_path, bag, kind):
    from viscover_ros.runs.bags import BagError, info, recover

    folder, data, _, truth = bag
    copy = _copy(tmp_path, bag, data, 'meta')
    bad = _corrupt(bag, kind)
    (copy / 'metadata.yaml').write_bytes(bad)
    with pytest.raises(BagError) as caught:
        info(copy)
    text = str(caught.value)
    assert '\n' not in text and 'metadata.yaml' in text and 'bag recover' in text, text
    report = recover(copy)
    assert 'rewrote metadata.yaml' in report['line'] and 'nothing to recover' not in report['line']
    assert (copy / 'metadata.yaml.corrupt').read_bytes() == bad
    assert (copy / 'bag.mcap').read_bytes() == data  # the MCAP file is left as it was
    assert info(copy) == info(folder)
    assert _messages(copy) == _union(truth)


def _info_cases(tmp_path, bag):
    """Yield (label, path, the file the message must name, words it must hold)."""
    folder, data, metadata, truth = bag
    flipped = bytearray(data)
    a = truth[3][0] + 200
    flipped[a:a + FLIPPED] = bytes(FLIPPED)
    yield 'flipped', _copy(tmp_path, bag, bytes(flipped), 'i_flip'), 'bag.mcap', 'damaged'
    yield 'cut', _copy(tmp_path, bag, data[:truth[9][1] + 5], 'i_cut'), 'bag.mcap', 'cut at'
    index = truth[3][1] + 20  # inside a message index: no chunk CRC covers it
    idx = bytearray(data)
    idx[index] ^= 0x01
    yield ('message_index', _copy(tmp_path, bag, bytes(idx), 'i_index'), 'bag.mcap',
           'data section fails its CRC')
    yield ('no_metadata', _copy(tmp_path, bag, data, 'i_nometa', metadata=False),
           'metadata.yaml', 'missing')
    for kind, words in [('not_utf8', 'not UTF-8'), ('not_yaml', 'not valid YAML'),
                        ('no_paths', "lacks the key 'relative_file_paths'"),
                        ('other_file', 'gone.mcap'), ('a_list', 'not rosbag2 metadata')]:
        copy = _copy(tmp_path, bag, data, f'i_{kind}')
        (copy / 'metadata.yaml').write_bytes(_corrupt(bag, kind))
        yield kind, copy, 'metadata.yaml', words
    garbage = tmp_path / 'i_garbage'
    garbage.mkdir()
    (garbage / 'x.mcap').write_bytes(b'not an mcap file at all\n' * 40)
    yield 'not_mcap', garbage, 'x.mcap', 'not an MCAP file'
    yield 'not_mcap_file', garbage / 'x.mcap', 'x.mcap', 'not an MCAP file'
    yield 'missing', tmp_path / 'nope', 'nope', 'no such bag'


def test_every_bag_info_error_is_one_line_naming_the_file(tmp_path, bag):
    seen = []
    for label, path, name, words in _info_cases(tmp_path, bag):
        rc, out, err = run_cli(['bag', 'info', path])
        assert rc == 2 and not out, (label, out)
        assert len(err.strip().splitlines()) == 1, (label, err)
        assert name in err and words in err, (label, err)
        for internal in ('Traceback', 'KeyError', 'codec', 'Expected metadata file',
                         'ReaderError', 'please report'):
            assert internal not in err, (label, err)
        seen.append(label)
    assert len(seen) == 12


def test_recover_keeps_every_chunk_of_a_bag_damaged_only_outside_its_chunks(tmp_path, bag):
    from viscover_ros.runs.bags import recover

    _, data, _, truth = bag
    idx = bytearray(data)
    idx[truth[3][1] + 20] ^= 0x01  # a message index
    copy = _copy(tmp_path, bag, bytes(idx), 'index')
    report = recover(copy)
    assert report['chunks'] == CHUNKS and report['dropped'] == 0
    assert 'data section fails its CRC' in report['line']
    assert _messages(copy) == _union(truth)


def test_a_damaged_length_in_the_last_chunk_is_damage_not_a_cut(tmp_path, bag):
    """A length running past the end of a file that ends with its footer was flipped, not
    cut: every other chunk is kept and the original is kept as damaged."""
    from viscover_ros.runs.bags import recover

    _, data, _, truth = bag
    start = truth[-1][0]
    damaged = bytearray(data)
    damaged[start + 1:start + 9] = (len(data) * 2).to_bytes(8, 'little')
    copy = _copy(tmp_path, bag, bytes(damaged), 'length')
    report = recover(copy)
    assert report['chunks'] == CHUNKS - 1 and report['dropped'] == 1, report['line']
    assert 'cut at' not in report['line'] and report['kept'].endswith('.damaged')
    assert _messages(copy) == _union(truth[:-1])


def test_a_metadata_folder_is_refused_in_one_line(tmp_path, bag):
    copy = _copy(tmp_path, bag, bag[1][:bag[3][5][1] + 3], 'metafolder', metadata=False)
    (copy / 'metadata.yaml').mkdir()
    rc, out, err = run_cli(['bag', 'recover', copy])
    assert rc == 2 and len(err.strip().splitlines()) == 1 and 'metadata.yaml: is a folder' in err
    assert sorted(p.name for p in copy.iterdir()) == ['bag.mcap', 'metadata.yaml']
