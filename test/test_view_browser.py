"""viscover view's page in a real browser: headless Chromium (Debian's), the network off.

The page loads from file:// with no request but its own file and its blob: modules, draws a
non-blank 3D canvas, logs no console error, and the slider changes what is drawn; the viewer's
state after a seek is the replay's (core.timeline); the play button replays; the per-robot
table shows every key of metrics.json; two runs are drawn side by side on one slider; a
decentralised run's map selector switches the voxels to one robot's own map, and the radio
contact it reports is the payload's.
Chromium is installed from Debian if missing (test/browser_helpers.py).
"""

import json

import numpy as np
import pytest

from browser_helpers import canvas_boxes, chromium_or_skip, png_pixels
from helpers import REPO, run_cli, wait_for
from viscover_ros.core import params as P
from viscover_ros.runs.files import write_run
from viscover_ros.sim.episode import run_episode
from viscover_ros.sim.timeline import build_timeline

pytestmark = pytest.mark.slow

BACKGROUND = (0x20, 0x25, 0x2b)  # the 3D view's clear colour


def make_run(folder, piazza, seed, strategy='coordinated'):
    params = P.resolve(overrides={'robots': 2, 'max_travel': 40.0, 'seed': seed,
                                  'strategy': strategy, 'scene': str(REPO / 'maps' / 'piazza')})
    result = run_episode(piazza, params)
    result.metrics['scene'] = str(REPO / 'maps' / 'piazza')
    for r in result.metrics['per_robot']:
        r['future_metric'] = 100 + r['robot']
    write_run(folder, result)
    return folder


@pytest.fixture(scope='module')
def browser():
    from viscover_ros.view.chromium import Browser

    with Browser(chromium_or_skip()) as b:
        yield b


@pytest.fixture(scope='module')
def runs(tmp_path_factory, piazza):
    base = tmp_path_factory.mktemp('browser')
    return make_run(base / 'a', piazza, 3), make_run(base / 'b', piazza, 5, 'random')


def canvas_pixels(browser, k=0):
    """Return the (H, W, 3) pixels of the k-th 3D canvas as the screen shows them."""
    return png_pixels(browser.screenshot(), canvas_boxes(browser)[k])


def seek_by_slider(browser, value):
    """Move the slider as a user does (its value, then an input event)."""
    browser.evaluate(f'(() => {{ const s = window.viscover.slider; s.value = {value}; '
                     f's.dispatchEvent(new Event("input")); }})()')


def non_blank(px):
    """Return (share of pixels that are not the background, distinct colours)."""
    share = float(np.mean(np.any(px != BACKGROUND, axis=2)))
    return share, len(np.unique(px.reshape(-1, 3), axis=0))


def test_the_page_loads_offline_and_draws(browser, runs, tmp_path):
    page = tmp_path / 'a.html'
    assert run_cli(['view', runs[0], '--out', page])[0] == 0
    browser.console.clear()
    browser.requests.clear()
    seconds = browser.open(page)
    assert browser.evaluate('window.viscover.error || null') is None
    assert browser.errors() == [], browser.console
    # only the page itself and the modules it made in memory: nothing from any network
    assert browser.requests[0] == page.resolve().as_uri()
    assert all(u.startswith(('file:', 'blob:', 'data:')) for u in browser.requests), \
        browser.requests
    end = canvas_pixels(browser)
    share, colours = non_blank(end)
    assert share > 0.3 and colours > 200, (share, colours)
    steps = browser.evaluate('window.viscover.steps[0]')
    assert browser.evaluate('window.viscover.value') == steps  # it opens at the end
    seek_by_slider(browser, 0)
    start = canvas_pixels(browser)
    assert non_blank(start)[0] > 0.2  # the scene is there before any view
    changed = float(np.mean(np.any(start != end, axis=2)))
    assert changed > 0.02, f'the slider changed {changed:.1%} of the pixels'
    assert browser.evaluate('JSON.stringify(window.viscover.shown())') == \
        json.dumps([{'step': 0, 'voxels': 0}], separators=(',', ':'))
    assert seconds < 120


def test_the_viewer_shows_the_replay_at_every_step_it_is_sent_to(browser, runs, piazza,
                                                                 tmp_path):
    page = tmp_path / 'a.html'
    assert run_cli(['view', runs[0], '--out', page])[0] == 0
    browser.open(page)
    metrics = json.loads((runs[0] / 'metrics.json').read_text())
    obs = np.loadtxt(runs[0] / 'observations.csv', delimiter=',', skiprows=1, ndmin=2)
    timeline = build_timeline(piazza, {**P.defaults(), **{
        k: v for k, v in metrics['params'].items() if k in P.BY_NAME}}, obs[:, 2:5])
    ids = browser.evaluate('Array.from(window.viscover.views[0].a.voxel)')
    assert ids == timeline.voxel.tolist()
    for step in (timeline.steps, 1, timeline.steps // 2, 0, timeline.steps - 1):
        seek_by_slider(browser, step)
        shown = browser.evaluate('(() => { const v = window.viscover.views[0]; return '
                                 '[v.voxelCount, Array.from(v.psi.slice(0, v.voxelCount))]; })()')
        slots, psi = timeline.psi_at(step)
        assert shown[0] == len(slots), step
        assert shown[1] == psi.tolist(), step
        label = browser.evaluate('document.querySelector(".view .now").textContent')
        assert f'{timeline.observed[step]:,} voxels observed' in label


def test_play_replays_and_the_tables_show_every_metric(browser, runs, tmp_path):
    page = tmp_path / 'a.html'
    assert run_cli(['view', runs[0], '--out', page])[0] == 0
    browser.open(page)
    header = browser.evaluate('[...document.querySelectorAll("table.per-robot th")]'
                              '.map(th => th.textContent)')
    metrics = json.loads((runs[0] / 'metrics.json').read_text())
    keys = {k for r in metrics['per_robot'] for k in r}
    assert set(header) == keys and 'future_metric' in header
    rows = browser.evaluate('[...document.querySelectorAll("table.metrics th")]'
                            '.map(th => th.textContent)')
    assert {k for k in metrics if k not in ('per_robot', 'params')} <= set(rows)
    seek_by_slider(browser, 0)
    browser.evaluate('document.querySelector("footer button").click()')
    assert wait_for(lambda: browser.evaluate('window.viscover.value') >= 2, timeout=30)
    browser.evaluate('document.querySelector("footer button").click()')  # pause
    assert browser.errors() == []


def test_two_runs_side_by_side_share_one_slider(browser, runs, tmp_path):
    page = tmp_path / 'ab.html'
    rc, stdout, err = run_cli(['view', *runs, '--out', page])
    assert rc == 0, err
    browser.console.clear()
    browser.open(page)
    assert browser.errors() == [] and browser.evaluate('window.viscover.error || null') is None
    assert len(canvas_boxes(browser)) == 2
    ends = [canvas_pixels(browser, k) for k in (0, 1)]
    assert all(non_blank(px)[0] > 0.3 for px in ends)
    seek_by_slider(browser, 0)
    for k in (0, 1):
        assert float(np.mean(np.any(canvas_pixels(browser, k) != ends[k], axis=2))) > 0.02
    # at 0 m each run shows the views its robots took before moving (their first ones)
    shown = json.loads(browser.evaluate('JSON.stringify(window.viscover.shown())'))
    for run, s in zip(runs, shown):
        obs = np.loadtxt(run / 'observations.csv', delimiter=',', skiprows=1, ndmin=2)
        assert s['step'] == int(np.argmax(obs[:, 5] > 0)) >= 2
    # halfway along the shared distance axis, each run shows its own step at that distance
    seek_by_slider(browser, 500)
    half = json.loads(browser.evaluate('JSON.stringify(window.viscover.shown())'))
    assert all(0 < s['step'] for s in half)


def test_the_map_selector_shows_each_robots_own_map(browser, piazza, tmp_path):
    from test_view import decode, PEER_SETTINGS, timeline_of

    params = P.resolve(overrides={**PEER_SETTINGS, 'scene': str(REPO / 'maps' / 'piazza')})
    result = run_episode(piazza, params)
    result.metrics['scene'] = str(REPO / 'maps' / 'piazza')
    write_run(tmp_path / 'peers', result)
    page = tmp_path / 'peers.html'
    assert run_cli(['view', tmp_path / 'peers', '--out', page])[0] == 0
    data, _, blob = decode(page.read_text())
    team = data['runs'][0]['team']
    browser.console.clear()
    browser.open(page)
    assert browser.errors() == [] and browser.evaluate('window.viscover.error || null') is None
    options = browser.evaluate('[...document.querySelectorAll("#map-select option")]'
                               '.map(o => o.textContent)')
    assert options == ['team (every view)', 'robot 0', 'robot 1', 'robot 2']
    steps = data['runs'][0]['timeline']['steps']
    team_end = browser.evaluate('JSON.stringify(window.viscover.shown())')
    team_pixels = canvas_pixels(browser)

    def select(value):
        browser.evaluate(f'(() => {{ const s = document.getElementById("map-select"); '
                         f's.value = "{value}"; s.dispatchEvent(new Event("change")); }})()')

    def shown():
        return browser.evaluate('(() => { const v = window.viscover.views[0]; return '
                                '[v.mapIndex, v.voxelCount, Array.from(v.psi.slice(0, '
                                'v.voxelCount))]; })()')

    for robot in (1, 0):
        select(robot + 1)
        a, timeline = timeline_of(team['maps'][robot]['arrays'], blob)
        for step in (steps, steps // 2, 1, 0, steps - 3):
            seek_by_slider(browser, step)
            own = int(np.searchsorted(a['held_step'], step, side='right'))
            slots, psi = timeline.psi_at(own)
            assert shown() == [robot + 1, len(slots), psi.tolist()], (robot, step)
            label = browser.evaluate('document.querySelector(".view .now").textContent')
            assert f"robot {robot}'s map: {own} of its {len(a['held_step'])} views held" in label
    seek_by_slider(browser, steps)
    robot_pixels = canvas_pixels(browser)
    assert float(np.mean(np.any(robot_pixels != team_pixels, axis=2))) > 0.005
    select(0)  # back to the team's map: as it was
    assert browser.evaluate('JSON.stringify(window.viscover.shown())') == team_end
    assert browser.evaluate('window.viscover.views[0].mapIndex') == 0
    # the contact lines drawn are the payload's pairs at each step
    off = array_of(blob, team['arrays']['contact_offsets'])
    pair = array_of(blob, team['arrays']['contact_pair'])
    for step in (0, 1, steps // 3, steps):
        seek_by_slider(browser, step)
        drawn = browser.evaluate('JSON.stringify(window.viscover.contacts()[0])')
        assert json.loads(drawn) == [[int(p) // 3, int(p) % 3]
                                     for p in pair[off[step]:off[step + 1]]], step
    assert browser.errors() == []


def array_of(blob, d):
    from test_view import array

    return array(blob, d)


def test_a_browser_session_leaves_nothing_in_the_temporary_folder():
    """Chromium's singleton socket folder (org.chromium.Chromium.XXXXXX) goes into the profile,
    and the profile is removed at close: nothing left in the temporary folder."""
    from pathlib import Path
    import tempfile

    from viscover_ros.view.chromium import Browser

    tmp = Path(tempfile.gettempdir())
    before = set(tmp.iterdir())
    with Browser(chromium_or_skip()) as b:
        b.call('Runtime.evaluate', expression='1 + 1')
        profile = Path(b.profile)
        assert profile.exists()
    assert not profile.exists()
    left = {p.name for p in set(tmp.iterdir()) - before
            if p.name.startswith(('org.chromium.', 'viscover-chromium-'))}
    assert not left, f'left in {tmp}: {sorted(left)}'
