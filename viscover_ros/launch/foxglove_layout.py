"""The Foxglove layouts of a live run (config/foxglove-layout.json, and
config/foxglove-layout-decentralised.json for a decentralised team), generated here.

`python -m viscover_ros.launch.foxglove_layout > config/foxglove-layout.json` writes the first,
with `--decentralised` the second; a test keeps the files equal to this module's output and
checks that every topic and message field they name exists in the graph. They are in the format
the Foxglove app exports and imports (Layouts, Import from file): panel configurations by id (a
panel's title in its foxglovePanelTitle) and a mosaic tree of splits.

The central team's:

- a 3D panel (fixed frame map): the occupancy grid, the scene points, the covered voxels as cubes
  coloured by their rgb field (blue psi 0, green 0.5, red 1), the TF frames (each robot's odom,
  base_link, camera and optical frames), the controller's markers (each robot's goal, camera
  frustum and name, the last decision's heat map), and per robot its true pose (ground_truth)
  and its plan, in the robot colours of `viscover view`;
- plots of /coverage/stats: voxels observed and full; mean coverage and its deviation from LimCov;
- the robots' states: a table of /coverage/stats.robots (lost, finished, state, distance,
  observations, ...) and the navigation state of each robot over time.

A decentralised team's (no central controller: each robot's node holds its own map):
- the 3D panel with each robot's own map, /robot_<i>/coverage/voxels and its markers, toggled
  per robot (robot 0's shown: the app subscribes only to what is shown), the occupancy grid of
  robot 0's map (every robot's is the scene's), the TF frames, every robot's true pose and plan
  as above (no scene points: a robot's scene/points is neither recorded nor served);
- plots of each robot's /robot_<i>/coverage/stats: voxels observed and mean coverage, one series
  per robot in its colour;
- radio_sim's /diagnostics in Foxglove's Diagnostics detail panel (robots located, messages
  delivered, lost, dropped, queued) and the kind of every peer message each robot sends over
  time (/robot_<i>/peers/out.kind: view, intent, sync, summary). No topic carries a count of
  each robot's peer messages (core.peers counts them; only headless runs report them).
"""

import argparse
import json

from viscover_ros.ros.topics import RADIO_STATUS

LAYOUT_ROBOTS = 8  # robots the layout has settings for (more are served, shown with defaults)
ROBOT_COLOURS = ('#d62728', '#2ca02c', '#1f77b4', '#ff7f0e', '#9467bd', '#8c564b', '#e377c2',
                 '#bcbd22', '#17becf', '#7f7f7f')  # viewer.js and figures.py: tab10's order
VOXEL_CUBE = 0.92  # [m] cube edge of the voxels (the default 1 m voxels, with a gap)
STATS = '/coverage/stats'
PEER_PANEL_ROBOTS = 4  # robots whose peer messages are drawn (a row each)
FILES = {False: 'config/foxglove-layout.json',
         True: 'config/foxglove-layout-decentralised.json'}  # by decentralised


def _series(path, label, colour=None):
    out = {'value': path, 'enabled': True, 'timestampMethod': 'receiveTime', 'label': label}
    if colour:
        out['color'] = colour
    return out


def _voxels(visible):
    return {'visible': visible, 'pointShape': 'cube', 'cubeSize': VOXEL_CUBE,
            'colorMode': 'rgb', 'colorField': 'rgb'}


def three_d(robots, decentralised=False):
    """Return the 3D panel's configuration (a decentralised team's: each robot's own map)."""
    if decentralised:  # every robot's occupancy grid is the scene's: robot 0's is shown
        topics = {'/robot_0/map': {'visible': True, 'colorMode': 'map', 'alpha': 0.6}}
        for r in range(robots):
            topics[f'/robot_{r}/coverage/voxels'] = _voxels(r == 0)
            topics[f'/robot_{r}/coverage/markers'] = {'visible': r == 0}
    else:
        topics = {
            '/map': {'visible': True, 'colorMode': 'map', 'alpha': 0.6},
            '/scene/points': {'visible': True, 'pointSize': 2, 'pointShape': 'circle',
                              'colorMode': 'flat', 'flatColor': '#b7bcc2ff'},
            '/coverage/voxels': _voxels(True),
            '/coverage/markers': {'visible': True},  # goals, frustums, names, the heat map
        }
    for r in range(robots):
        c = ROBOT_COLOURS[r % len(ROBOT_COLOURS)]
        ns = f'/robot_{r}'
        topics[f'{ns}/ground_truth'] = {'visible': True, 'type': 'arrow',
                                        'arrowScale': [1.6, 0.35, 0.35], 'color': c}
        topics[f'{ns}/plan'] = {'visible': True, 'type': 'line', 'lineWidth': 0.12,
                                'gradient': [c, c]}
    return {
        'cameraState': {'perspective': True, 'distance': 110, 'phi': 50, 'thetaOffset': -30,
                        'targetOffset': [0, 0, 0], 'target': [0, 0, 0],
                        'targetOrientation': [0, 0, 0, 1], 'fovy': 45, 'near': 0.5,
                        'far': 5000},
        'followMode': 'follow-none',
        'followTf': 'map',
        'scene': {'backgroundColor': '#20252b', 'transforms': {'showLabel': True,
                                                                'axisScale': 1.5}},
        'transforms': {},
        'topics': topics,
        'layers': {'grid': {'visible': True, 'layerId': 'foxglove.Grid', 'instanceId': 'grid',
                            'label': 'Grid', 'frameId': 'map', 'size': 100, 'divisions': 10,
                            'lineWidth': 1, 'color': '#4a525aff', 'position': [0, 0, 0],
                            'rotation': [0, 0, 0], 'order': 1}},
        'publish': {'type': 'point', 'poseTopic': '/move_base_simple/goal',
                    'pointTopic': '/clicked_point', 'poseEstimateTopic': '/initialpose',
                    'poseEstimateXDeviation': 0.5, 'poseEstimateYDeviation': 0.5,
                    'poseEstimateThetaDeviation': 0.26179939},
        'imageMode': {},
    }


PLOT = {'showXAxisLabels': True, 'showYAxisLabels': True, 'showLegend': True,
        'legendDisplay': 'floating', 'showPlotValuesInLegend': True, 'isSynced': True,
        'xAxisVal': 'timestamp', 'sidebarDimension': 240}


def _document(config, mosaic):
    return {'configById': config, 'globalVariables': {}, 'userNodes': {},
            'playbackConfig': {'speed': 1}, 'layout': mosaic}


def _column(panels):
    """Return a mosaic column of ``panels`` (ids, top to bottom), each about as high."""
    if len(panels) == 1:
        return panels[0]
    half = len(panels) // 2
    return {'direction': 'column', 'splitPercentage': 100 * half // len(panels),
            'first': _column(panels[:half]), 'second': _column(panels[half:])}


def layout(robots=LAYOUT_ROBOTS, decentralised=False):
    """Return the layout document (dict) with settings for ``robots`` robots (a
    decentralised team's with ``decentralised``)."""
    if decentralised:
        return _decentralised(robots)
    config = {
        '3D!viscover': three_d(robots),
        'Plot!voxels': {**PLOT, 'foxglovePanelTitle': 'voxels observed', 'paths': [
            _series(f'{STATS}.voxels_observed', 'voxels observed |F u E|', '#1f77b4'),
            _series(f'{STATS}.voxels_full', 'voxels full |F|', '#ff7f0e')]},
        'Plot!coverage': {**PLOT, 'foxglovePanelTitle': 'coverage', 'paths': [
            _series(f'{STATS}.mean_coverage', 'mean coverage (psi over F)', '#2ca02c'),
            _series(f'{STATS}.coverage_deviation', 'deviation from LimCov', '#d62728')]},
        'Table!robots': {'topicPath': f'{STATS}.robots', 'foxglovePanelTitle': 'robots'},
        'StateTransitions!robots': {
            'foxglovePanelTitle': 'navigation', 'isSynced': True,
            'paths': [_series(f'/robot_{r}/nav_status.status', f'robot {r} navigation')
                      for r in range(min(robots, 4))]},
    }
    mosaic = {'direction': 'row', 'splitPercentage': 62, 'first': '3D!viscover',
              'second': {'direction': 'column', 'splitPercentage': 50,
                         'first': {'direction': 'column', 'splitPercentage': 50,
                                   'first': 'Plot!voxels', 'second': 'Plot!coverage'},
                         'second': {'direction': 'column', 'splitPercentage': 55,
                                    'first': 'Table!robots',
                                    'second': 'StateTransitions!robots'}}}
    return _document(config, mosaic)


def _decentralised(robots):
    """Return a decentralised team's layout document: each robot's own map and stats, the
    radio's diagnostics and the peer messages."""
    def per_robot(field):
        return [_series(f'/robot_{r}{STATS}.{field}', f'robot {r}',
                        ROBOT_COLOURS[r % len(ROBOT_COLOURS)]) for r in range(robots)]

    config = {
        '3D!viscover': three_d(robots, decentralised=True),
        'Plot!voxels': {**PLOT, 'foxglovePanelTitle': "voxels observed in each robot's map",
                        'paths': per_robot('voxels_observed')},
        'Plot!coverage': {**PLOT, 'foxglovePanelTitle': "mean coverage of each robot's map",
                          'paths': per_robot('mean_coverage')},
        # Foxglove's "Diagnostics - Detail": the status's values as a table
        'DiagnosticStatusPanel!radio': {
            'foxglovePanelTitle': 'radio (radio_sim)', 'topicToRender': '/diagnostics',
            'selectedHardwareId': RADIO_STATUS, 'selectedName': RADIO_STATUS,
            'collapsedSections': [], 'splitFraction': 0.5},
        'StateTransitions!peers': {
            'foxglovePanelTitle': 'peer messages sent', 'isSynced': True,
            'paths': [_series(f'/robot_{r}/peers/out.kind', f'robot {r} sends')
                      for r in range(min(robots, PEER_PANEL_ROBOTS))]},
    }
    mosaic = {'direction': 'row', 'splitPercentage': 62, 'first': '3D!viscover',
              'second': _column(['Plot!voxels', 'Plot!coverage', 'DiagnosticStatusPanel!radio',
                                 'StateTransitions!peers'])}
    return _document(config, mosaic)


def connect_line(port, decentralised=False):
    """Return the line the launcher says once the bridge serves on ``port``: where to connect
    the app, and which layout file to import."""
    return f'Foxglove: connect the app to ws://localhost:{port} (layout: {FILES[decentralised]})'


def render(robots=LAYOUT_ROBOTS, decentralised=False):
    """Return the layout as the text of its file (FILES[decentralised])."""
    return json.dumps(layout(robots, decentralised), indent=2) + '\n'


def main(argv=None):
    """Print a layout: the central team's, or with --decentralised a decentralised team's."""
    parser = argparse.ArgumentParser(
        prog='python -m viscover_ros.launch.foxglove_layout',
        description=f'print the Foxglove layout ({FILES[False]}; with --decentralised, '
                    f'{FILES[True]})')
    parser.add_argument('--decentralised', action='store_true',
                        help="a decentralised team's: each robot's own map, the radio")
    args = parser.parse_args(argv)
    print(render(decentralised=args.decentralised), end='')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
