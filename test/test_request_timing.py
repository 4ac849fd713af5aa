"""The controller's account of where a next_goal's time goes (nodes/request_timing.py).

A fake steady clock plays timelines: a request that waits for its robot's observation, which
arrives, is fused, then wakes the request; one that needs no wait; one whose wait times out.
The phases must add up to the request's own time and be attributed to the right stage.
"""

import os

import pytest

from viscover_ros.ros import request_timing as T


@pytest.fixture
def clock(monkeypatch):
    now = {'t': 100.0}
    monkeypatch.setattr(T.time, 'monotonic', lambda: now['t'])
    monkeypatch.setattr(T.time, 'time', lambda: 1e9 + now['t'])
    return now


def row_of(timer):
    return dict(zip(T.TIMING_HEADER, timer.rows[-1]))


def load_bench():
    """Return benchmarks/load.py as a module."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / 'benchmarks' / 'load.py'
    spec = importlib.util.spec_from_file_location('load_bench', path)
    load = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(load)
    return load


def test_a_request_that_waits_for_its_observation(clock):
    timer = T.RequestTimer()
    phases = timer.request(3)  # t = 100: the request arrives, its view is not fused yet
    clock['t'] = 100.5
    timer.observation(3, 100.5, 100.52)  # the view arrives at 100.5, fused by 100.52
    timer.observation(4, 100.52, 100.6)  # another robot's view does not count
    clock['t'] = 100.53
    phases.ready(waited=True)
    clock['t'] = 100.54
    phases.locked()
    clock['t'] = 100.55
    phases.decided()
    clock['t'] = 100.56
    phases.done(True)
    r = row_of(timer)
    assert r['robot'] == 3 and r['received_wall_s'] == pytest.approx(1e9 + 100.0)
    assert r['wait_arrival_s'] == pytest.approx(0.5)
    assert r['fusion_s'] == pytest.approx(0.02)
    assert r['wake_s'] == pytest.approx(0.01)
    assert r['lock_s'] == pytest.approx(0.01)
    assert r['decision_s'] == pytest.approx(0.01)
    assert r['server_s'] == pytest.approx(0.56)
    assert (r['waited'], r['success']) == (1, 1)


def test_a_fusion_under_way_when_the_request_arrives_counts_from_its_arrival(clock):
    timer = T.RequestTimer()
    timer.observation(1, 99.9, 99.95)  # an older view, before the request
    phases = timer.request(1)
    clock['t'] = 100.2
    timer.observation(1, 99.98, 100.2)  # its fusion started before the request arrived
    phases.ready(waited=True)
    phases.locked()
    phases.decided()
    phases.done(False)
    r = row_of(timer)
    assert r['wait_arrival_s'] == 0.0
    assert r['fusion_s'] == pytest.approx(0.2)
    assert r['success'] == 0


def test_no_wait_and_a_timed_out_wait(clock):
    timer = T.RequestTimer()
    timer.observation(2, 99.0, 99.1)
    phases = timer.request(2)
    phases.ready(waited=False)  # its view was fused before it came
    clock['t'] = 100.004
    phases.locked()
    phases.decided()
    phases.done(True)
    r = row_of(timer)
    assert r['wait_arrival_s'] == r['fusion_s'] == 0.0 and r['waited'] == 0
    assert r['lock_s'] == pytest.approx(0.004)
    phases = timer.request(2)
    clock['t'] = 103.004  # observation_wait ran out: nothing was fused for it
    phases.ready(waited=True)
    phases.done(True)
    r = row_of(timer)
    assert r['wait_arrival_s'] == pytest.approx(3.0) and r['fusion_s'] == 0.0
    assert r['server_s'] == pytest.approx(3.0)
    assert len(timer.rows) == 2


def test_the_load_benchmark_reads_the_timing_file_the_controller_writes(clock, tmp_path):
    """benchmarks/load.py joins the explorers' calls with next_goal_timing.csv as the controller
    writes it (its text column too: a number-only reader failed on 'own')."""

    from viscover_ros.runs.files import csv_text

    load = load_bench()
    timer = T.RequestTimer()
    for robot, service in ((2, 'own'), (3, 'team')):
        phases = timer.request(robot, service)
        clock['t'] += 0.01
        phases.ready(waited=False)
        phases.locked()
        clock['t'] += 0.02
        phases.decided()
        phases.done(True)
    path = tmp_path / T.TIMING_FILE
    path.write_text(csv_text(T.TIMING_HEADER, timer.rows))
    calls = [(2, 1e9 + 100.04, 0.04, True), (3, 1e9 + 100.07, 0.04, True)]
    out = load.breakdown(calls, path)
    assert out['matched'] == 2 and out['own_service_share'] == pytest.approx(0.5)
    assert out['decision_s']['mean_ms'] == pytest.approx(20.0)
    assert out['transport_s']['mean_ms'] == pytest.approx(10.0)


def test_the_request_s_stamp_splits_the_transport(clock, tmp_path):
    """inbound_s: from the request's stamp (its send time) to the callback; the benchmark
    splits the transport there (the answer's way back is the rest); an unusable stamp (none,
    or after the callback) gives nan, and the split is left out for that row."""
    import math

    from viscover_ros.runs.files import csv_text

    timer = T.RequestTimer()
    phases = timer.request(1, 'own', sent=1e9 + 100.0 - 0.03)  # sent 30 ms before its callback
    clock['t'] += 0.02
    phases.ready(waited=False)
    phases.locked()
    phases.decided()
    phases.done(True)
    assert row_of(timer)['inbound_s'] == pytest.approx(0.03)
    for sent in (None, 0.0, 1e9 + 100.02 + 5.0):
        timer.request(1, 'own', sent=sent).done(True)
        assert math.isnan(row_of(timer)['inbound_s'])

    load = load_bench()
    path = tmp_path / T.TIMING_FILE
    path.write_text(csv_text(T.TIMING_HEADER, timer.rows[:1]))
    # the explorer saw 80 ms: 30 in, 20 in the controller, so 30 for the answer's way back
    out = load.breakdown([(1, 1e9 + 100.05, 0.08, True)], path)
    assert out['transport_s']['mean_ms'] == pytest.approx(60.0)
    assert out['inbound_s']['mean_ms'] == pytest.approx(30.0)
    assert out['outbound_s']['mean_ms'] == pytest.approx(30.0)


def test_dds_timestamps_split_the_way_in(clock, tmp_path):
    """sender_s: the stamp to DDS's write (the explorer's process); queue_s: DDS's receipt to
    the callback (the controller's queue); the benchmark's DDS delivery is the rest of
    inbound_s. Unknown timestamps (0) or ones out of order give nan, not a wrong split."""
    import math

    from viscover_ros.runs.files import csv_text

    timer = T.RequestTimer()
    callback = 1e9 + 100.0
    # stamped 50 ms before its callback, written by DDS 20 ms after its stamp, received 5 ms
    # after that: 25 ms in the controller's queue
    phases = timer.request(1, 'own', sent=callback - 0.05, written=callback - 0.03,
                           received=callback - 0.025)
    phases.done(True)
    row = row_of(timer)
    assert row['inbound_s'] == pytest.approx(0.05)
    assert row['sender_s'] == pytest.approx(0.02)
    assert row['queue_s'] == pytest.approx(0.025)
    for written, received in ((0, 0), (callback + 1.0, callback - 0.01),
                              (callback - 0.03, callback - 0.04)):
        timer.request(1, 'own', sent=callback - 0.05, written=written,
                      received=received).done(True)
        row = row_of(timer)
        assert math.isnan(row['sender_s']) or written == callback - 0.03
        assert math.isnan(row['queue_s']), (written, received)
    timer.request(1, 'own', sent=None, written=callback - 0.03,
                  received=callback - 0.025).done(True)
    assert math.isnan(row_of(timer)['sender_s']) and math.isnan(row_of(timer)['queue_s'])

    load = load_bench()
    path = tmp_path / T.TIMING_FILE
    path.write_text(csv_text(T.TIMING_HEADER, timer.rows[:1]))
    out = load.breakdown([(1, callback + 0.02, 0.08, True)], path)
    assert out['inbound_s']['mean_ms'] == pytest.approx(50.0)
    assert out['sender_s']['mean_ms'] == pytest.approx(20.0)
    assert out['delivery_s']['mean_ms'] == pytest.approx(5.0)
    assert out['queue_s']['mean_ms'] == pytest.approx(25.0)


def test_the_cpu_meter_reads_each_main_thread_s_time_on_and_waiting_for_a_cpu():
    """benchmarks/load.py's CpuMeter: a child that spins for a second ran about a second (its
    main thread's schedstat), a parent that sleeps did not; both by kind."""
    from pathlib import Path
    import subprocess
    import sys

    if not Path('/proc/self/task').exists():
        pytest.skip('Linux /proc only')
    load = load_bench()
    parent = subprocess.Popen([sys.executable, '-c', (
        'import subprocess, sys; subprocess.run([sys.executable, "-c", '
        '"import time\\nt = time.process_time()\\nwhile time.process_time() - t < 1.2: pass"])')])
    meter = load.CpuMeter(parent.pid)
    parent.wait(60)
    meter.stop()
    main = meter.main_threads()
    assert set(main) == {'launcher', 'other'}, main
    assert 0.5 <= main['other']['ran_s'] <= 1.3, main
    assert main['launcher']['ran_s'] < 0.5, main
    assert all(v['waited_s'] >= 0 for v in main.values())


def test_the_load_benchmark_joins_a_decentralised_teams_timing_files(clock, tmp_path):
    """A decentralised team has one next_goal_timing.csv per robot's node: the benchmark
    matches each explorer call with its own robot's file, as it does with one file."""
    from viscover_ros.runs.files import csv_text

    timer = T.RequestTimer()
    for robot in (0, 1):
        phases = timer.request(robot, 'own', sent=1e9 + 100.0 - 0.03)
        phases.ready(waited=False)
        phases.locked()
        phases.decided()
        phases.done(True)
    load = load_bench()
    calls = [(0, 1e9 + 100.05, 0.08, True), (1, 1e9 + 100.05, 0.08, True)]
    one = tmp_path / T.TIMING_FILE
    one.write_text(csv_text(T.TIMING_HEADER, timer.rows))
    files = []
    for robot in (0, 1):
        path = tmp_path / f'robot_{robot}' / T.TIMING_FILE
        path.parent.mkdir()
        path.write_text(csv_text(T.TIMING_HEADER, [r for r in timer.rows if r[0] == robot]))
        files.append(path)
    both = load.breakdown(calls, files)
    assert both['matched'] == 2
    assert both == load.breakdown(calls, one)
    assert load.breakdown(calls, files[:1])['matched'] == 1


def test_load_reads_the_hosts_steal_time_from_proc_stat(monkeypatch, tmp_path):
    """load.py reports how much CPU the host took from the machine while a team ran: the
    eighth figure of /proc/stat's cpu line, in clock ticks; None where it cannot be read."""
    import builtins

    load = load_bench()
    stat = tmp_path / 'stat'
    stat.write_text('cpu  5554666 1315397 750924 3341306 22667 0 26536 640742 0 0\n'
                    'cpu0 1 2 3 4 5 6 7 8 0 0\n')
    real_open = builtins.open
    monkeypatch.setattr(builtins, 'open', lambda p, *a, **k: real_open(
        stat if p == '/proc/stat' else p, *a, **k))
    assert load.steal_s() == pytest.approx(640742 / os.sysconf('SC_CLK_TCK'))
    stat.write_text('cpu  1 2 3\n')  # a kernel without the column
    assert load.steal_s() is None
    stat.unlink()
    assert load.steal_s() is None
