"""`viscover bag recover`: any cut, the original never lost (run it twice, thrice), any path form,
one line saying what was recovered."""

import shutil

import pytest

from helpers import run_cli

MESSAGES = 600
PER_CHUNK = 100


def _write_bag(folder):
    """Write a rosbag2 folder of MESSAGES std_msgs/String in chunks of PER_CHUNK; return the
    .mcap path."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_typestore, Stores

    store = get_typestore(Stores.ROS2_KILTED)
    String = store.types['std_msgs/msg/String']
    with Writer(folder, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection('/chatter', String.__msgtype__, typestore=store)
        d = w.add_connection('/other', String.__msgtype__, typestore=store)
        for i in range(MESSAGES):
            data = store.serialize_cdr(String(data=f'{i}' * 50), String.__msgtype__)
            w.write(c if i % 3 else d, 10**9 + i, data)
            if i % PER_CHUNK == PER_CHUNK - 1:
                w.storage.close_chunk()  # what the recorder does every second
    return folder / f'{folder.name}.mcap'


def _chunk_ends(path):
    """Return [(end offset of a chunk record, messages in it)] read with mcap alone."""
    from mcap.records import Chunk, Message
    from mcap.stream_reader import breakup_chunk, StreamReader

    out = []
    with open(path, 'rb') as f:
        for record in StreamReader(f, emit_chunks=True).records:
            if isinstance(record, Chunk):
                n = sum(isinstance(r, Message) for r in breakup_chunk(record))
                out.append((f.tell(), n))
    return out


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    folder = tmp_path_factory.mktemp('bags') / 'bag'
    mcap = _write_bag(folder)
    return folder, mcap.read_bytes(), _chunk_ends(mcap)


def _cut_copy(tmp_path, bag, size, name='bag'):
    folder, data, _ = bag
    copy = tmp_path / name
    copy.mkdir()
    (copy / 'bag.mcap').write_bytes(data[:size])  # a recorder killed: no metadata.yaml
    return copy


def _offsets(bag):
    _, data, ends = bag
    size = len(data)
    near = [e + d for e, _ in ends for d in (-1, 0, 1)]
    return sorted({7, 8, 30, 100, *near, size - 100, size - 7, size - 1})


def _messages_before(bag, cut):
    return sum(n for end, n in bag[2] if end <= cut)


def test_every_cut_recovers_its_complete_chunks_and_keeps_the_original(tmp_path, bag):
    from viscover_ros.runs.bags import info

    _, data, ends = bag
    assert len(ends) == MESSAGES // PER_CHUNK
    for cut in _offsets(bag):
        copy = _cut_copy(tmp_path, bag, cut, f'cut_{cut}')
        want = _messages_before(bag, cut)
        rc, out, err = run_cli(['bag', 'recover', copy])
        assert 'Traceback' not in out + err
        if want == 0:
            assert rc == 2 and len(err.splitlines()) == 1 and 'no complete chunk' in err, err
            assert sorted(p.name for p in copy.iterdir()) == ['bag.mcap']  # untouched
            assert (copy / 'bag.mcap').read_bytes() == data[:cut]
            continue
        assert rc == 0, (cut, err)
        lines = out.splitlines()
        assert len(lines) == 1 and f'recovered {want} messages' in lines[0], (cut, out)
        assert 'kept as bag.mcap.truncated' in lines[0]
        assert (copy / 'bag.mcap.truncated').read_bytes() == data[:cut]
        counts = info(copy)
        assert sum(n for _, n in counts.values()) == want
        assert not [p for p in copy.iterdir() if p.name.startswith('.')]
        # twice: the repaired bag is complete, nothing changes, nothing is lost
        before = {p.name: p.read_bytes() for p in copy.iterdir()}
        rc, out, _ = run_cli(['bag', 'recover', copy])
        assert rc == 0 and 'nothing to recover' in out
        assert {p.name: p.read_bytes() for p in copy.iterdir()} == before


def test_a_complete_bag_is_left_alone(tmp_path, bag):
    folder, data, _ = bag
    copy = tmp_path / 'bag'
    shutil.copytree(folder, copy)
    before = {p.name: p.read_bytes() for p in copy.iterdir()}
    rc, out, _ = run_cli(['bag', 'recover', copy])
    assert rc == 0 and f'complete ({MESSAGES} messages on 2 topics); nothing to recover' in out
    assert {p.name: p.read_bytes() for p in copy.iterdir()} == before
    (copy / 'metadata.yaml').unlink()  # complete data, metadata lost: only that is written
    rc, out, _ = run_cli(['bag', 'recover', copy])
    assert rc == 0 and 'wrote its missing metadata.yaml' in out
    assert (copy / 'bag.mcap').read_bytes() == data
    assert sorted(p.name for p in copy.iterdir()) == ['bag.mcap', 'metadata.yaml']


def test_a_second_truncation_is_kept_beside_the_first(tmp_path, bag):
    _, data, ends = bag
    copy = _cut_copy(tmp_path, bag, ends[2][0] + 10)
    assert run_cli(['bag', 'recover', copy])[0] == 0
    # the recorder is killed again into the same folder (a rerun over the repaired one)
    (copy / 'metadata.yaml').unlink()
    (copy / 'bag.mcap').write_bytes(data[:ends[4][0] + 10])
    rc, out, err = run_cli(['bag', 'recover', copy])
    assert rc == 0 and 'kept as bag.mcap.truncated.1' in out, err
    assert (copy / 'bag.mcap.truncated').read_bytes() == data[:ends[2][0] + 10]
    assert (copy / 'bag.mcap.truncated.1').read_bytes() == data[:ends[4][0] + 10]


@pytest.mark.parametrize('form', ['dot', 'slash', 'file', 'relative', 'home'])
def test_any_path_form(tmp_path, bag, monkeypatch, form):
    _, _, ends = bag
    copy = _cut_copy(tmp_path, bag, ends[1][0] + 3)
    sub = tmp_path / 'elsewhere'
    sub.mkdir()
    arg = {'dot': '.', 'slash': f'{copy}/', 'file': str(copy / 'bag.mcap'),
           'relative': '../bag', 'home': '~/bag'}[form]
    monkeypatch.chdir(copy if form == 'dot' else sub)
    monkeypatch.setenv('HOME', str(tmp_path))
    rc, out, err = run_cli(['bag', 'recover', arg])
    assert rc == 0, err
    assert f'recovered {_messages_before(bag, ends[1][0] + 3)} messages' in out
    assert (copy / 'bag.mcap.truncated').exists()


def test_a_channel_added_mid_file_is_recovered_with_its_offered_qos(tmp_path):
    """The recorder adds a topic once its publisher appears (issue 6), so a channel record can
    come after chunks of other topics; the recovered bag has both topics, every message of
    the complete chunks, and each topic's offered QoS profiles (a replay serves /map latched)."""
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_typestore, Stores
    import yaml

    from viscover_ros.runs.bags import info

    def qos(durability):
        never = QosTime(0, 0)
        return Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, durability, never, never,
                   QosLiveliness.AUTOMATIC, never, False)

    store = get_typestore(Stores.ROS2_KILTED)
    String = store.types['std_msgs/msg/String']

    def text(t):
        return store.serialize_cdr(String(data=t), String.__msgtype__)

    folder = tmp_path / 'bag'
    with Writer(folder, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        first = w.add_connection('/chatter', String.__msgtype__, typestore=store,
                                 offered_qos_profiles=[qos(QosDurability.VOLATILE)])
        for i in range(50):
            w.write(first, 10**9 + i, text(f'a{i}'))
        w.storage.close_chunk()
        late = w.add_connection('/map_like', String.__msgtype__, typestore=store,
                                offered_qos_profiles=[qos(QosDurability.TRANSIENT_LOCAL)])
        for i in range(50, 100):
            conn = late if i % 2 else first
            w.write(conn, 10**9 + i, text(f'b{i}'))
        w.storage.close_chunk()
        w.write(first, 10**9 + 200, text('lost'))
    mcap = folder / 'bag.mcap'
    ends = _chunk_ends(mcap)
    assert len(ends) == 3
    cut = ends[1][0] + 5  # the third chunk (1 message) is cut: 100 messages are whole
    data = mcap.read_bytes()
    mcap.write_bytes(data[:cut])
    (folder / 'metadata.yaml').unlink()
    rc, out, err = run_cli(['bag', 'recover', folder])
    assert rc == 0, err
    assert 'recovered 100 messages on 2 topics' in out
    assert info(folder) == {'/chatter': ('std_msgs/msg/String', 75),
                            '/map_like': ('std_msgs/msg/String', 25)}
    doc = yaml.safe_load((folder / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    topics = {t['topic_metadata']['name']: t['topic_metadata']
              for t in doc['topics_with_message_count']}
    durability = {name: [q['durability'] for q in meta['offered_qos_profiles']]
                  for name, meta in topics.items()}
    assert durability == {'/chatter': ['volatile'], '/map_like': ['transient_local']}
