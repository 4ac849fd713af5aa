"""A killed node's Fast DDS shared-memory segments do not outlive its launch (launch/shm.py),
and no segment a live process holds, nor one that was there before, is ever removed.

The unit tests use a folder standing for /dev/shm; the ROS test runs a real graph, SIGKILLs its
explorer once the launcher has seen the explorer's segments, and meanwhile has an unrelated
process hold a file named like a segment of the launch's own domain.
"""

import json
import os
from pathlib import Path
import subprocess
import sys
import textwrap

import pytest

from ros_helpers import domain_id, PIAZZA, requires_ros
from viscover_ros.launch import shm


def test_segment_names_group_a_segments_files():
    assert shm.segment('fastdds_port50161') == 'fastdds_port50161'
    assert shm.segment('fastdds_port50161_el') == 'fastdds_port50161'
    assert shm.segment('sem.fastdds_port50161_mutex') == 'fastdds_port50161'
    assert shm.segment('fastdds_766a7896447f3101_el') == 'fastdds_766a7896447f3101'
    assert shm.segment('fastrtps_port7411') == 'fastrtps_port7411'
    assert shm.segment('sem.mp-2ch_kzvw') is None and shm.segment('lttng-ust-wait-6') is None


def test_only_this_launchs_unheld_new_segments_are_removed(tmp_path):
    d = 7  # ports 9150..9399
    old = ['fastdds_port9161', 'fastdds_port9161_el']  # there before the launch: kept
    for name in old:
        (tmp_path / name).write_bytes(b'')
    tracker = shm.ShmTracker(d, shm=tmp_path)
    made = {'fastdds_port9163': ['fastdds_port9163', 'fastdds_port9163_el',
                                 'sem.fastdds_port9163_mutex'],  # the domain's: removed
            'fastdds_port9399': ['fastdds_port9399'],  # held open below: kept
            'fastdds_port9400': ['fastdds_port9400'],  # another domain's, never seen: kept
            'fastdds_0123456789abcdef': ['fastdds_0123456789abcdef',
                                         'fastdds_0123456789abcdef_el'],  # seen: removed
            'fastdds_fedcba9876543210': ['fastdds_fedcba9876543210']}  # never seen: kept
    for names in made.values():
        for name in names:
            (tmp_path / name).write_bytes(b'\0' * 64)
    tracker.seen |= {'fastdds_0123456789abcdef', 'fastdds_port9161'}
    held = open(tmp_path / 'fastdds_port9399', 'rb')  # a live process (this one) holds it
    try:
        assert tracker.clean() == ['fastdds_0123456789abcdef', 'fastdds_port9163']
    finally:
        held.close()
    assert sorted(os.listdir(tmp_path)) == sorted(
        old + ['fastdds_port9399', 'fastdds_port9400', 'fastdds_fedcba9876543210'])


def test_a_mapped_segment_is_held(tmp_path):
    import mmap

    (tmp_path / 'fastdds_00000000000000aa').write_bytes(b'\0' * 4096)
    with open(tmp_path / 'fastdds_00000000000000aa', 'r+b') as f:
        m = mmap.mmap(f.fileno(), 4096)
    try:  # the file is closed, the mapping stays: /proc/PID/maps shows it
        assert 'fastdds_00000000000000aa' in shm.in_use(tmp_path)
    finally:
        m.close()
    assert 'fastdds_00000000000000aa' not in shm.in_use(tmp_path)


DRIVER = textwrap.dedent("""
    import json, signal, subprocess, sys
    from viscover_ros.core import params as P
    from viscover_ros.launch import shm
    from viscover_ros.launch.launcher import Launcher

    scene, run_dir, domain = sys.argv[1], sys.argv[2], int(sys.argv[3])
    params = P.resolve(None, {'robots': 1, 'max_travel': 40.0, 'sim_rate': 25.0})
    fake = f'/dev/shm/fastdds_port{7400 + 250 * domain + 249}'  # in this launch's range
    state = {}

    def progress(stats, elapsed, *_):  # the status line's storage line too
        if 'killed' in state:
            return
        explorer = next(c for c in launcher.children if c.name.endswith('explorer'))
        held = shm._held(explorer.proc.pid, shm.SHM)
        if not held or not held <= launcher.shm.seen:
            return  # not up yet, or the launcher has not looked since
        state['holder'] = subprocess.Popen(
            [sys.executable, '-c', 'import sys; f = open(sys.argv[1], "wb"); print("ready", '
             'flush=True); sys.stdin.read()', fake], stdin=subprocess.PIPE,
            stdout=subprocess.PIPE, text=True)
        assert state['holder'].stdout.readline() == 'ready\\n'
        explorer.proc.send_signal(signal.SIGKILL)
        state['killed'] = sorted(held)

    launcher = Launcher(scene, params, run_dir, domain, echo=lambda t: None,
                        progress=progress, startup_timeout=90)
    result = launcher.run()
    print(json.dumps({'killed': state.get('killed'), 'fake': fake, 'status': result.status,
                      'before': sorted(launcher.shm.before)}), flush=True)
    present = sorted({shm.segment(n) for n in __import__('os').listdir('/dev/shm')} - {None})
    used = sorted(shm.in_use())
    print(json.dumps({'present': present, 'used': used}), flush=True)
    state['holder'].stdin.close()
    state['holder'].wait()
""")


@pytest.mark.ros
@requires_ros
def test_a_killed_explorer_leaves_no_segment_and_a_held_one_stays(tmp_path):
    driver = tmp_path / 'driver.py'
    driver.write_text(DRIVER)
    env = {**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    done = subprocess.run([sys.executable, str(driver), str(PIAZZA), str(tmp_path / 'run'),
                           str(domain_id())], capture_output=True, text=True, timeout=240,
                          env=env)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-3000:]
    first, second = (json.loads(line) for line in done.stdout.splitlines()[-2:])
    fake = Path(first['fake'])
    try:
        assert first['killed'], 'the explorer was never killed'
        assert first['status'] == 1, 'a killed explorer is a crash'
        assert any(not s.startswith('fastdds_port') for s in first['killed']), \
            'the explorer had a participant segment of its own'
        left = [s for s in first['killed'] if s in second['present']
                and s not in second['used'] and s not in first['before']]
        assert not left, f'segments of the killed explorer left in /dev/shm: {left}'
        assert fake.name in second['present'], 'a segment a live process held was removed'
    finally:
        fake.unlink(missing_ok=True)
