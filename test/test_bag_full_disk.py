"""A bag on a disk that fills: closed at its last commit point, with its summary, CRCs and
metadata.yaml, so that it reads (runs/bagwriter.py); and a write's ENOSPC names its file
(util/atomic.py)."""

import errno
import os

import pytest

from helpers import small_tmpfs
from viscover_ros.runs import bags
from viscover_ros.runs.bagwriter import checked, mcap_writer

pytestmark = pytest.mark.skipif(not checked(), reason='commit points need a checked rosbags')


def _store():
    from rosbags.typesys import get_typestore, Stores

    store = get_typestore(Stores.ROS2_KILTED)
    return store, store.types['std_msgs/msg/String']


def _read(folder):
    from rosbags.highlevel import AnyReader

    store, _ = _store()
    with AnyReader([folder], default_typestore=store) as reader:
        return [reader.deserialize(raw, c.msgtype).data for c, _, raw in reader.messages()]


def test_close_committed_keeps_exactly_what_was_committed(tmp_path):
    store, String = _store()
    w = mcap_writer(tmp_path / 'bag')
    w.open()
    a = w.add_connection('/a', String.__msgtype__, typestore=store)
    for i in range(30):
        w.write(a, 10**9 + i, store.serialize_cdr(String(data=f'a{i}'), String.__msgtype__))
    w.commit()
    # a channel added after the commit, and messages that never reach one
    b = w.add_connection('/b', String.__msgtype__, typestore=store)
    for i in range(7):
        w.write(b, 2 * 10**9 + i, store.serialize_cdr(String(data=f'b{i}'),
                                                       String.__msgtype__))
    assert w.committed_messages() == 30
    w.close_committed()
    assert bags.check(tmp_path / 'bag')  # complete, every CRC right, metadata.yaml reads
    assert _read(tmp_path / 'bag') == [f'a{i}' for i in range(30)]
    info = bags.info(tmp_path / 'bag')
    assert info['/a'][1] == 30 and info['/b'][1] == 0


def test_a_bag_that_fills_its_disk_is_closed_at_its_last_commit(tmp_path):
    store, String = _store()
    with small_tmpfs(tmp_path / 'disk', '1m') as disk:
        # what the recorder holds for the close: the summary and metadata.yaml fit in it
        reserve = disk / 'reserve'
        reserve.write_bytes(bytes(64 << 10))
        w = mcap_writer(disk / 'bag')
        w.open()
        c = w.add_connection('/chatter', String.__msgtype__, typestore=store)
        written = committed = 0
        with pytest.raises(OSError) as err:
            while True:
                w.write(c, 10**9 + written, store.serialize_cdr(
                    String(data=f'{written:06d}' + 'x' * 2000), String.__msgtype__))
                written += 1
                if written % 20 == 0:
                    w.commit()
                    committed = written
        assert err.value.errno == errno.ENOSPC
        reserve.unlink()
        w.close_committed()
        assert bags.check(disk / 'bag')
        got = _read(disk / 'bag')
        assert len(got) == committed > 100
        assert got == [f'{i:06d}' + 'x' * 2000 for i in range(committed)]


def test_an_atomic_write_that_fills_the_disk_names_its_file(tmp_path):
    from viscover_ros.util import atomic

    with small_tmpfs(tmp_path / 'disk', '64k') as disk:
        target = disk / 'metrics.json'
        with pytest.raises(OSError) as err:
            atomic.write_bytes(target, bytes(1 << 20))
        assert err.value.errno == errno.ENOSPC
        assert err.value.filename == str(target)
        assert os.listdir(disk) == []  # no temporary left behind
