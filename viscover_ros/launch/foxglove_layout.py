"""The Foxglove layout of a live run (config/foxglove-layout.json), generated here.

`python -m viscover_ros.launch.foxglove_layout > config/foxglove-layout.json` writes it; a test
keeps the file equal to this module's output and checks that every topic and message field it names
exists in the graph. It is in the format the Foxglove app exports and imports (Layouts, Import
from file): panel configurations by id (a panel's title in its foxglovePanelTitle) and a mosaic
tree of splits.

- a 3D panel (fixed frame map): the occupancy grid, the scene points, the covered voxels as cubes
  coloured by their rgb field (blue psi 0, green 0.5, red 1), the TF frames (each robot's odom,
  base_link, camera and optical frames), the controller's markers (each robot's goal, camera
  frustum and name, the last decision's heat map), and per robot its true pose (ground_truth)
  and its plan, in the robot colours of `viscover view`;
- plots of /coverage/stats: voxels observed and full; mean coverage and its deviation from LimCov;
- the robots' states: a table of /coverage/stats.robots (lost, finished, state, distance,
  observations, ...) and the navigation state of each robot over time.
"""

import json

LAYOUT_ROBOTS = 8  # robots the layout has settings for (more are served, shown with defaults)
ROBOT_COLOURS = ('#d62728', '#2ca02c', '#1f77b4', '#ff7f0e', '#9467bd', '#8c564b', '#e377c2',
                 '#bcbd22', '#17becf', '#7f7f7f')  # viewer.js and figures.py: tab10's order
VOXEL_CUBE = 0.92  # [m] cube edge of the voxels (the default 1 m voxels, with a gap)
STATS = '/coverage/stats'


def _series(path, label, colour=None):
    out = {'value': path, 'enabled': True, 'timestampMethod': 'receiveTime', 'label': label}
    if colour:
        out['color'] = colour
    return out


def three_d(robots):
    """Return the 3D panel's configuration."""
    topics = {
        '/map': {'visible': True, 'colorMode': 'map', 'alpha': 0.6},
        '/scene/points': {'visible': True, 'pointSize': 2, 'pointShape': 'circle',
                          'colorMode': 'flat', 'flatColor': '#b7bcc2ff'},
        '/coverage/voxels': {'visible': True, 'pointShape': 'cube', 'cubeSize': VOXEL_CUBE,
                             'colorMode': 'rgb', 'colorField': 'rgb'},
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


def layout(robots=LAYOUT_ROBOTS):
    """Return the layout document (dict) with settings for ``robots`` robots."""
    plot = {'showXAxisLabels': True, 'showYAxisLabels': True, 'showLegend': True,
            'legendDisplay': 'floating', 'showPlotValuesInLegend': True, 'isSynced': True,
            'xAxisVal': 'timestamp', 'sidebarDimension': 240}
    config = {
        '3D!viscover': three_d(robots),
        'Plot!voxels': {**plot, 'foxglovePanelTitle': 'voxels observed', 'paths': [
            _series(f'{STATS}.voxels_observed', 'voxels observed |F u E|', '#1f77b4'),
            _series(f'{STATS}.voxels_full', 'voxels full |F|', '#ff7f0e')]},
        'Plot!coverage': {**plot, 'foxglovePanelTitle': 'coverage', 'paths': [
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
    return {'configById': config, 'globalVariables': {}, 'userNodes': {},
            'playbackConfig': {'speed': 1}, 'layout': mosaic}


def render(robots=LAYOUT_ROBOTS):
    """Return the layout as the text of config/foxglove-layout.json."""
    return json.dumps(layout(robots), indent=2) + '\n'


if __name__ == '__main__':
    print(render(), end='')
