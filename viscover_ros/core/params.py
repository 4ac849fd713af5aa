"""The one parameter schema of viscover: names, defaults, units, ranges and who reads them.

Every parameter is declared once, here or (a decentralised team's, the roles) in
core/params_peers.py; core/schema.py is what a parameter is made of. The params file under
``config/`` holds them all in one ``/**`` section (names are unique across nodes): rcl ranks a
node-specific section above a command-line ``-p name:=value`` (``/**`` too), so a flat file is
what lets ``-p`` override it for every node. Each ROS node declares only its own parameters
(its section and the shared ones); the headless runner reads the same file;
docs/ros-interface.md's parameter table is generated from this table (a test keeps the three
in step). ``live`` parameters may change in a running node through its parameter services,
each naming the component the change reaches (``applies``); the others are read-only there.
"""

from pathlib import Path

from viscover_ros.core.params_peers import parse_roles, PEER_PARAMS
from viscover_ros.core.schema import (
    ADAPTER,
    Applies,
    CAMERA,
    CONTROLLER,
    DIFFDRIVE,
    EXPLORER,
    FOXGLOVE,
    FRAME,
    FRAME_PREFIX,
    key_section,
    LAUNCHER,
    LIFECYCLE_MANAGER,
    MAX_FRAME_CHARS,
    Param,
    RECORDER,
    SCENE_BUILD,
    section_key,
    SECTIONS,
    SHARED,
)
from viscover_ros.util import yamlio
from viscover_ros.util.errors import ConfigError
from viscover_ros.util.idlists import parse_ids

STRATEGIES = ('coordinated', 'uncoordinated', 'random', 'random_heading', 'coordinated_plus')
REWARD_SCALES = ('view', 'voxels')
START_AREAS = ('centroid', 'origin')
LOCALISATIONS = ('amcl', 'exact', 'open_loop')
ALPHA_READINGS = ('variance', 'sd', 'ros1_diff')  # sim.motion's readings of the alphas
ERROR_MODELS = ('stage', 'executed')  # sim.motion's odometry error models
NEGATIVE_UTILITY = ('move', 'stop', 'reward')  # core.planner: when no move is worth its cost


PARAMS = (
    # --- shared by every node: the camera, the scene, the team ---
    Param('scene', SHARED, 'piazza', 'scene bundle: a folder, or a name looked up in ./maps/ '
          'and then in the installed share/viscover_ros/maps/'),
    Param('robots', SHARED, 2, 'robots of the initial team (ids 0..robots-1; others may join up '
          'to max_robots)', 'robots', 1, 256),
    Param('robot_id', SHARED, 0, 'id of the robot a per-robot node serves (diffdrive_sim, '
          'explorer)', '', 0, 255),
    Param('seed', SHARED, 0, 'seed of every random generator of the run', '', 0, 2**31 - 1),
    Param('fov_deg', SHARED, 30.0, 'camera field of view, full cone angle (eq. 4)', 'deg',
          0.0, 180.0, lo_open=True, hi_open=True),
    Param('delta_min', SHARED, 1.0, 'focus limit: nearer points are not seen (eq. 6)', 'm', 0.0),
    Param('delta_max', SHARED, 30.0, 'resolution limit: farther points are not seen (eq. 5)',
          'm', 0.0, lo_open=True),
    Param('camera_height', SHARED, 1.5, 'optical centre height above the ground plane z = 0',
          'm', 0.0, lo_open=True),
    Param('occlusion', SHARED, False,
          'hide points behind occupied voxels (an extension; the paper has no occlusion)'),
    Param('occlusion_min_points', SHARED, 2,
          'scene points a voxel must hold to block the view when occlusion is on', 'points', 1),
    Param('map_frame', SHARED, 'map', 'frame id of the map (world) frame', name_rule=FRAME),
    Param('frame_prefix', SHARED, '',
          "prefix of a robot's own frames (empty: from the namespace, /robot_0 gives robot_0/)",
          name_rule=FRAME_PREFIX),
    Param('odom_frame', SHARED, 'odom',
          "frame id of a robot's odometry frame (after the prefix)", name_rule=FRAME),
    Param('base_frame', SHARED, 'base_link', "frame id of a robot's body (after the prefix)",
          name_rule=FRAME),
    Param('camera_frame', SHARED, 'camera_link',
          'frame id of the camera body, x forward (REP 103; after the prefix)', name_rule=FRAME),
    Param('optical_frame', SHARED, 'camera_optical_frame',
          'frame id of the camera optical frame, z forward, x right, y down (after the prefix)',
          name_rule=FRAME),
    Param('truth_frame', SHARED, 'ground_truth/base_link',
          "frame id of a simulated robot's true body pose, a child of map_frame beside the "
          "odom -> base_link tree of its belief (after the prefix)", name_rule=FRAME),
    Param('max_travel', SHARED, 100.0,
          'battery of each robot, in metres of straight driving (turning spends it too: '
          'turn_energy)', 'm', 0.0, lo_open=True),
    Param('turn_energy', SHARED, 0.25,
          'battery spent per radian turned (differential drive: each wheel of a robot of track '
          'b rolls b/2 per radian turned in place; 0.25 = a 0.5 m track)', 'm/rad', 0.0),
    Param('max_robots', SHARED, 64,
          'most robots the controller and the camera serve at once: robots beyond the initial '
          'team join on their first request or view up to this many', 'robots', 1, 256,
          applies=Applies.TEAM),
    Param('signing', SHARED, True,
          "sign the team's traffic (observations and their acknowledgements, next_goal "
          'requests and answers, explorer states, stop requests) and drop what is not signed '
          'by a key of the team; with it the managed nodes take parameter changes and '
          'lifecycle transitions only signed (set_parameters_signed, change_state_signed; '
          'docs/design.md, "Signed team traffic")'),
    Param('key_file', SHARED, '',
          'key file (viscover keys; viscover launch makes them): the team key for the '
          "coverage_controller and camera_sim, the robot's own for its explorer and "
          'observation_adapter'),
    Param('signing_window', SHARED, 60.0,
          'signed messages older than this are refused as stale (a replay to a restarted '
          "node); the team's clocks must agree within it", 's', 0.0, lo_open=True),
    Param('autostart', SHARED, True,
          'the managed nodes (coverage_controller, camera_sim, diffdrive_sim) configure and '
          'activate themselves as they start; false: they wait unconfigured for a lifecycle '
          'manager (viscover launch sets it false and starts lifecycle_manager; '
          'ros/lifecycle.py)'),
    # --- the central coverage controller (planner) ---
    Param('strategy', CONTROLLER, 'coordinated', 'goal selection strategy (a running controller '
          'switches to uncoordinated only if it started so)', '', choices=STRATEGIES,
          applies=Applies.PLANNER),
    Param('alpha', CONTROLLER, 15.0,
          'reward weight of the utility alpha * rew - moveCost (eq. 14); with reward_scale view, '
          'what a view of only unseen voxels is worth in metres of travel', 'm', 0.0,
          applies=Applies.PLANNER),
    Param('negative_utility', CONTROLLER, 'move',
          "when every candidate's utility is negative (nothing is worth its move): move (the "
          "argmax regardless, the paper's greedy rule: under Stage's model the cheapest move is "
          'a turn in place, a new view for turn_energy), stop (weigh every free cell of the map '
          'instead of the local grid, take the best there if it is worth its move, else end the '
          "robot's run, stop reason no_gain) or reward (the same, but instead of stopping take "
          'the candidate of the most reward on the map, cost aside, while any has some)', '',
          choices=NEGATIVE_UTILITY, applies=Applies.PLANNER),
    Param('reward_scale', CONTROLLER, 'view',
          'unit of rew in the utility: view (rew / (lim_cov x voxels in a view), so a view of '
          'only unseen voxels is worth 1 whatever the voxel size) or voxels (the plain sum of '
          'eq. 12, SPEC.md)', '', choices=REWARD_SCALES, applies=Applies.PLANNER),
    Param('lim_cov', CONTROLLER, 0.5, 'expected coverage of a new observation, LimCov (eq. 11)',
          '', 0.0, 1.0, lo_open=True, applies=Applies.PLANNER),
    Param('local_grid_cells', CONTROLLER, 21,
          'side of the square local grid of candidate cells (odd)', 'cells', 1, 100001,
          applies=Applies.PLANNER),
    Param('candidates', CONTROLLER, 'local',
          "candidate cells: the paper's local grid, or every free cell of the map", '',
          choices=('local', 'map'), applies=Applies.PLANNER),
    Param('move_cost', CONTROLLER, 'straight',
          'travel part of moveCost: straight line (paper) or path length on the grid', '',
          choices=('straight', 'path'), applies=Applies.PLANNER),
    Param('rotation_cost', CONTROLLER, 1.0,
          'moveCost of a 180 degree turn (SPEC: 1 m, as the paper defines alpha)', 'm/pi', 0.0,
          applies=Applies.PLANNER),
    Param('reservation_timeout', CONTROLLER, 120.0,
          'coordinated_plus: a reservation with no observation after this long is dropped',
          's', 0.0, lo_open=True, applies=Applies.CONTROLLER),
    Param('robot_timeout', CONTROLLER, 30.0,
          'a robot whose explorer is silent (no heartbeat, no request) for this long is marked '
          'lost', 's', 0.0, lo_open=True, applies=Applies.TEAM),
    Param('stats_period', CONTROLLER, 1.0, 'period of /coverage/stats and /coverage/voxels', 's',
          0.0, lo_open=True, applies=Applies.NODE),
    Param('checkpoint', CONTROLLER, '',
          'fused-map checkpoint file, loaded at start when it exists (empty: none)'),
    Param('checkpoint_every', CONTROLLER, 1,
          'a checkpoint is due after this many fused observations (and whenever a sender '
          'waits for an acknowledgement, and at shutdown); see checkpoint_period',
          'observations', 1, applies=Applies.CHECKPOINTS),
    Param('checkpoint_period', CONTROLLER, 0.5,
          'a checkpoint due after fusions is written at most this often, in a background '
          'thread; a robot that stops, is lost or comes back is written at once. Observations '
          'are acknowledged to their senders once in a written checkpoint', 's', 0.0,
          applies=Applies.CHECKPOINTS),
    Param('cpu_affinity', CONTROLLER, '',
          "CPUs the controller's process runs on, as taskset -c writes them (1, 0,2-3; empty: "
          'wherever the system runs it); viscover launch then keeps the rest of the graph off '
          "them, so that the controller never waits for the simulated team's CPU",
          numbers_as_text=True),
    Param('run_dir', CONTROLLER, '',
          'folder for metrics.json, observations.csv and decisions.csv, brought up to date every '
          'stats_period (rows appended) '
          '(empty: none)'),
    Param('observation_wait', CONTROLLER, 3.0,
          "a next_goal request waits this long for the robot's latest observation to be fused",
          's', 0.0, applies=Applies.REQUESTS),
    Param('observation_window', SHARED, 16,
          'observation senders (camera_sim, observation_adapter): unacknowledged observations '
          'kept per robot for resending; a view waits (back-pressure) while this many are '
          'unacknowledged', 'messages', 1, 1000),
    Param('observation_resend', SHARED, 5.0,
          'observation senders: an observation the controller has not acknowledged for this '
          'long is sent again, the wait doubling with each send up to 8 times this (one it '
          'reports missing is resent at once)', 's', 0.0,
          lo_open=True, applies=Applies.SENDERS),
    # --- the camera simulator ---
    Param('observe_on_arrival', CAMERA, False,
          'also observe when a robot reports an arrival on nav_status (for goals not sent by '
          'an explorer, which asks for its views itself)', applies=Applies.NODE),
    Param('observation_history', CAMERA, 10,
          'observations kept for late or restarted subscribers (transient local depth)',
          'messages', 1, 1000),
    Param('camera_output', CAMERA, 'observations',
          'observations: publish Observation and serve robot_<i>/observe; features: publish '
          'what each camera sees as robot_<i>/features (PointCloud2 in its optical frame) for '
          'an observation_adapter, as a real camera would', '',
          choices=('observations', 'features')),
    Param('features_rate', CAMERA, 2.0, 'camera_output features: clouds per second per robot',
          'Hz', 0.0, 100.0, lo_open=True, applies=Applies.NODE),
    Param('camera_robots', CAMERA, '',
          'robots this camera serves, as ids and ranges (3, 0-3; empty: the team, 0..robots-1 '
          "and those that join up to max_robots); a decentralised team's launch gives each "
          "robot (or each container's robots) a camera of its own", numbers_as_text=True),
    Param('step_dir', CAMERA, '',
          "folder where the camera keeps each robot's next view step and the views it sent "
          'that are not acknowledged yet (robot_<i>/camera_step.json, written before the view '
          'is sent) so that a restarted camera goes on from that step and sends those views '
          'again (empty: steps kept in memory only, across a lifecycle cleanup)'),
    # --- the differential-drive simulator (one per robot) ---
    Param('start_x', DIFFDRIVE, 0.0, 'start position x in the map frame', 'm'),
    Param('start_y', DIFFDRIVE, 0.0, 'start position y in the map frame', 'm'),
    Param('start_yaw', DIFFDRIVE, 0.0, 'start heading in the map frame', 'rad'),
    Param('max_linear_speed', DIFFDRIVE, 1.0, 'linear velocity limit (from the next goal on)',
          'm/s', 0.0, lo_open=True, applies=Applies.BODY),
    Param('max_angular_speed', DIFFDRIVE, 1.0, 'angular velocity limit (from the next goal on)',
          'rad/s', 0.0, lo_open=True, applies=Applies.BODY),
    Param('max_linear_accel', DIFFDRIVE, 1.0, 'linear acceleration limit (from the next goal on)',
          'm/s^2', 0.0, lo_open=True, applies=Applies.BODY),
    Param('max_angular_accel', DIFFDRIVE, 2.0,
          'angular acceleration limit (from the next goal on)', 'rad/s^2', 0.0, lo_open=True,
          applies=Applies.BODY),
    Param('odom_alpha1', DIFFDRIVE, 0.2,
          'odometry noise of rotation from rotation (amcl alpha1; the paper: 0.2, read as '
          'odom_alpha_reading says), drawn per control step', 'rad^2/rad^2', 0.0,
          applies=Applies.BODY),
    Param('odom_alpha2', DIFFDRIVE, 0.2,
          'odometry noise of rotation from translation (amcl alpha2)', 'rad^2/m^2', 0.0,
          applies=Applies.BODY),
    Param('odom_alpha3', DIFFDRIVE, 0.2,
          'odometry noise of translation from translation (amcl alpha3)', 'm^2/m^2', 0.0,
          applies=Applies.BODY),
    Param('odom_alpha4', DIFFDRIVE, 0.2,
          'odometry noise of translation from rotation (amcl alpha4)', 'm^2/rad^2', 0.0,
          applies=Applies.BODY),
    Param('odom_alpha_reading', DIFFDRIVE, 'variance',
          'how the alphas make the noise: variance (sd = sqrt(a1 rot^2 + a2 trans^2), as nav2 '
          'and ROS 1 amcl diff-corrected read them: the paper says variance), sd (sd = '
          'a1 |rot| + a2 |trans|, viscover before) or ros1_diff (sd = a1 rot^2 + a2 trans^2, '
          'ROS 1 amcl diff); units as for variance', '', choices=ALPHA_READINGS,
          applies=Applies.BODY),
    Param('odom_error_model', DIFFDRIVE, 'stage',
          'where the odometry error goes: stage (the body moves as commanded, the odometry '
          'reading carries the error, as in Stage 2D) or executed (the body executes the noisy '
          'motion, the odometry reports the commanded one: viscover before)', '',
          choices=ERROR_MODELS, applies=Applies.BODY),
    Param('sim_rate', DIFFDRIVE, 1.0, 'simulation speed factor (2 = twice real time)', 'x', 0.0,
          lo_open=True, applies=Applies.NODE),
    Param('update_rate', DIFFDRIVE, 20.0,
          'kinematics, odometry and /tf publishing rate (wall clock)', 'Hz', 0.0, lo_open=True,
          applies=Applies.NODE),
    Param('fault_stall_goal', DIFFDRIVE, 0,
          'fault injection: the robot freezes (stays ACTIVE) on this goal number (0: never)',
          'goal', 0, applies=Applies.NODE),
    Param('fault_reject_goal', DIFFDRIVE, 0,
          'fault injection: this goal number is rejected (navigate_to_pose answers not '
          'accepted; 0: never)', 'goal', 0, applies=Applies.NODE),
    Param('localisation', DIFFDRIVE, 'amcl',
          'what the robot navigates on: amcl (a particle filter on the odometry and a simulated '
          'laser on the map, closed loop), exact (closed loop on the true pose) or open_loop '
          '(turn, drive, turn per route leg, no correction within a leg)', '',
          choices=LOCALISATIONS),
    Param('xy_goal_tolerance', DIFFDRIVE, 0.25,
          'a goal is reached when the estimate is this close to it (nav2 default; from the next '
          'goal on)', 'm', 0.0, lo_open=True, applies=Applies.BODY),
    Param('yaw_goal_tolerance', DIFFDRIVE, 0.25,
          'and its heading within this of the goal heading (nav2 default; from the next goal '
          'on)', 'rad', 0.0, lo_open=True, applies=Applies.BODY),
    Param('control_step', DIFFDRIVE, 0.5,
          'closed loop: the follower re-aims, and the odometry noise and the localisation '
          'update are applied, after each straight step of at most this length (from the next '
          'goal on)', 'm', 0.0, lo_open=True, applies=Applies.BODY),
    Param('particles', DIFFDRIVE, 300, 'amcl: particles of the localisation filter',
          'particles', 10, 100000),
    Param('laser_beams', DIFFDRIVE, 60, 'amcl: laser beams used per update (nav2 amcl max_beams)',
          'beams', 1, 10000),
    Param('laser_max_range', DIFFDRIVE, 30.0,
          'amcl: laser range; farther obstacles give no return', 'm', 0.0, lo_open=True),
    Param('laser_sigma_hit', DIFFDRIVE, 0.2,
          'amcl: std of a beam end point around the nearest obstacle, likelihood field model',
          'm', 0.0, lo_open=True),
    Param('initial_pose_sd_xy', DIFFDRIVE, 0.1,
          'amcl: std of the initial position estimate around the start pose', 'm', 0.0),
    Param('initial_pose_sd_yaw', DIFFDRIVE, 0.05,
          'amcl: std of the initial heading estimate around the start heading', 'rad', 0.0),
    # --- the explorer (one per robot): the paper's loop ---
    Param('max_steps', EXPLORER, 1000,
          'safety limit on goals per robot (with turn_energy > 0 a 100 m battery allows at '
          'most about 510 goals, so it does not bind)', 'goals', 1, applies=Applies.NODE),
    Param('stuck_timeout', EXPLORER, 60.0,
          'a goal with no motion for this long (wall clock) is cancelled and blacklisted', 's',
          0.0, lo_open=True, applies=Applies.NODE),
    Param('request_log', EXPLORER, '',
          'CSV of every next_goal call (time, latency, success), written at exit (empty: none)'),
    Param('request_timeout', EXPLORER, 15.0,
          'wait for one service answer before retrying (above observation_wait)', 's',
          0.0, lo_open=True, applies=Applies.NODE),
    Param('in_process_navigation', EXPLORER, True,
          'drive a simulator hosted in the same process (--robots-per-process) by direct calls '
          'instead of its navigate_to_pose action, which it still serves to every other '
          'client'),
    Param('heartbeat_period', EXPLORER, 1.0,
          'explorer_state is repeated this often, unless a next_goal request went out within '
          "it: the controller's sign that the explorer lives", 's', 0.0, lo_open=True,
          applies=Applies.NODE),
    # --- the recorder (rosbag2 folder, MCAP storage) ---
    Param('bag_path', RECORDER, '', 'rosbag2 folder to write (must not exist)'),
    Param('record_topics', RECORDER, '',
          'comma-separated topic names to record (absolute, e.g. /map,/tf); a name may carry '
          'its type as /map=nav_msgs/msg/OccupancyGrid, else the type is discovered',
          max_chars=65536),
    # --- the observation adapter (one per real robot): features + TF -> Observation ---
    Param('observe_timeout', ADAPTER, 2.0,
          'observe waits this long for a features cloud taken after the request, and its '
          'transform', 's', 0.0, lo_open=True, applies=Applies.NODE),
    # --- the Foxglove bridge (viscover launch --foxglove): not live, the server is bound at start
    Param('foxglove_host', FOXGLOVE, '127.0.0.1',
          'address the Foxglove WebSocket server binds (0.0.0.0: every interface)'),
    Param('foxglove_port', FOXGLOVE, 8765, 'port of the Foxglove WebSocket server', '', 1,
          65535),
    # --- the launcher and the headless runner: the episode ---
    Param('start_area', LAUNCHER, 'centroid',
          "centre of the start area: centroid (of the free cells, the paper's centre of the "
          "map) or origin (the map origin: the centroid of the photographers' cameras)", '',
          choices=START_AREAS),
    Param('start_area_radius', LAUNCHER, 10.0,
          "robots start at random free cells within this distance of the start area's centre",
          'm', 0.0, lo_open=True),
    Param('stuck_moves', LAUNCHER, 3,
          'headless episode: a robot whose goal this many moves in a row failed to get it '
          'closer is stuck, and the goal is blacklisted (0 disables)', 'moves', 0),
    Param('progress_timeout', LAUNCHER, 60.0,
          'headless episode: a robot with no progress to its goal for this long (simulated '
          'time) is stuck, and the goal is blacklisted (0 disables)', 's', 0.0),
    Param('stuck_blacklist_radius', LAUNCHER, 2.0,
          "headless episode: a stuck robot's goal is blacklisted with the cells within this "
          'distance of it', 'm', 0.0),
    # --- building a scene bundle (viscover scene build / synth) ---
    Param('voxel_size', SCENE_BUILD, 1.0, 'voxel edge s', 'm', 0.0, lo_open=True),
    Param('grid_offset', SCENE_BUILD, 0.0,
          'shift of the voxel lattice (and the occupancy cells) along x, y and z, in voxels: '
          'checks that a result does not hinge on where the lattice falls', 'voxels', 0.0, 1.0,
          hi_open=True),
    Param('obstacle_min_z', SCENE_BUILD, 0.3, 'lowest height that counts as an obstacle', 'm'),
    Param('obstacle_max_z', SCENE_BUILD, 2.0, 'highest height that counts as an obstacle', 'm'),
    Param('occupied_threshold', SCENE_BUILD, 1,
          'a cell is occupied when its obstacle band holds more than this many points '
          '(footnote 6)', 'points', 0),
    Param('inflate_radius', SCENE_BUILD, 0.0,
          'grow occupied cells by this radius (robot footprint)', 'm', 0.0),
    Param('outlier_neighbors', SCENE_BUILD, 20,
          'statistical outlier removal: neighbours considered (0 disables)', 'points', 0),
    Param('outlier_std_ratio', SCENE_BUILD, 2.0,
          'statistical outlier removal: drop points this many std beyond the mean distance', '',
          0.0, lo_open=True),
    Param('crop_percentile', SCENE_BUILD, 99.0,
          'keep points within this percentile of horizontal distance from the cameras', '%', 0.0,
          100.0, lo_open=True),
    Param('ground_percentile', SCENE_BUILD, 5.0,
          'ground height = this percentile of point heights under the cameras', '%', 0.0, 100.0),
    # --- the lifecycle manager (viscover launch): nav2_lifecycle_manager's job ---
    Param('managed_nodes', LIFECYCLE_MANAGER, '',
          'the managed nodes to bring up, fully qualified names separated by commas, in '
          "order (nav2's node_names); brought down in the reverse order", '',
          max_chars=1 << 20),
    Param('bringup', LIFECYCLE_MANAGER, True,
          "configure and activate managed_nodes at start (nav2's autostart); false: wait for "
          'a manage_nodes STARTUP'),
    Param('lifecycle_check_period', LIFECYCLE_MANAGER, 1.0,
          'how often the manager looks in the graph for each managed node (a new process is '
          'asked its state) and brings back up one that was restarted (unconfigured while the '
          'system is active)', 's', 0.0,
          lo_open=True),
    Param('transition_timeout', LIFECYCLE_MANAGER, 30.0,
          "how long one node's transition may take before the bring-up fails", 's', 0.0,
          lo_open=True),
) + PEER_PARAMS

BY_NAME = {p.name: p for p in PARAMS}
PREFIXED_FRAMES = ('odom_frame', 'base_frame', 'camera_frame', 'optical_frame', 'truth_frame')
assert len(BY_NAME) == len(PARAMS), 'duplicate parameter name'


def defaults():
    """Return ``{name: default}`` for every parameter."""
    return {p.name: p.default for p in PARAMS}


def section_params(section, include_shared=True):
    """Return the parameters a node named ``section`` declares (its block, plus ``/**``)."""
    return [p for p in PARAMS
            if p.section == section or (include_shared and p.section == SHARED)]


def validate(values):
    """Return a copy of ``values`` checked against the schema; raise ConfigError if any is bad.

    Unknown names are refused; so are bad types and values out of range, with the name and the
    allowed range in the message. Cross-parameter rules (delta_min < delta_max) are checked too.
    """
    out = {}
    for name, value in values.items():
        if name not in BY_NAME:
            raise ConfigError(f'unknown parameter {str(name)[:80]!r}')
        out[name] = BY_NAME[name].check(value)
    merged = {**defaults(), **out}
    for name in PREFIXED_FRAMES:
        if len(merged['frame_prefix'] + merged[name]) > MAX_FRAME_CHARS:
            raise ConfigError(f'parameter {name}: with frame_prefix, more than '
                              f'{MAX_FRAME_CHARS} characters')
    if merged['delta_min'] >= merged['delta_max']:
        raise ConfigError(
            f'parameter delta_min: {merged["delta_min"]!r} must be below delta_max '
            f'({merged["delta_max"]!r})')
    if merged['local_grid_cells'] % 2 == 0:
        raise ConfigError(
            f'parameter local_grid_cells: {merged["local_grid_cells"]} must be odd '
            f'(the grid is centred on the robot)')
    if merged['obstacle_min_z'] >= merged['obstacle_max_z']:
        raise ConfigError('parameter obstacle_min_z: must be below obstacle_max_z')
    parse_roles(merged['roles'])
    parse_robot_ids(merged['camera_robots'])
    return out


def parse_robot_ids(text, what='camera_robots'):
    """Return the robot ids of ``text``, ids and ranges as '3' or '0,2-3' write them, a
    sorted tuple of ints (0..255); () for an empty text (the whole team).

    Raise ConfigError naming ``what`` when the text is malformed.
    """
    hi = BY_NAME['robot_id'].hi
    return parse_ids(text, f'parameter {what}: {{text!r}} is not a list of robot ids like 3 '
                     'or 0,2-3', f'parameter {what}: {{part!r}} in {{text!r}} is not a range '
                     f'of robot ids (0..{hi})', hi)


def parse_override(text):
    """Parse ``NAME=VALUE`` into ``(name, value)`` checked by the schema.

    VALUE is read as one YAML 1.2 value (util.yamlio: 1e6 and 1e-9 are numbers, 010 is ten);
    for a string parameter it is taken as written.
    """
    if '=' not in text:
        raise ConfigError(f'override {text!r}: expected NAME=VALUE')
    name, raw = text.split('=', 1)
    name = name.strip()
    if name not in BY_NAME:
        raise ConfigError(f'unknown parameter {name[:80]!r}')
    value = yamlio.scalar(raw)
    if BY_NAME[name].kind is str and not isinstance(value, str):
        value = raw
    return name, BY_NAME[name].check(value)


def load_yaml(path):
    """Read a params file (``/**`` then ``ros__parameters``); return ``{name: value}``.

    ``/**`` may hold any parameter (the layout render_yaml writes). The older layout, one
    section per node (``/**/explorer``, ``launcher``, ...), is read too. Sections that are not
    viscover's are refused, as are unknown names and, in a node's section, another node's
    parameters, so that a typo cannot silently leave a default in force. The file is read by
    util.yamlio (bounded, YAML 1.2 numbers); every problem is a one-line ConfigError naming
    the file.
    """
    path = Path(path)
    try:
        doc = yamlio.load(path, 'parameters file')
    except yamlio.YamlError as exc:
        raise ConfigError(str(exc)) from None
    if doc is None:
        return {}
    if not isinstance(doc, dict):
        raise ConfigError(f'{path}: expected a mapping of node names, found '
                          f'{type(doc).__name__}')
    values = {}
    for key, block in doc.items():
        section = key_section(str(key))
        if section is None:
            raise ConfigError(f'{path}: unknown section {str(key)[:80]!r} (expected one of '
                              f'{", ".join(section_key(s) for s in SECTIONS)})')
        if not isinstance(block, dict) or set(block) != {'ros__parameters'}:
            raise ConfigError(f'{path}: section {section!r} must hold only ros__parameters')
        params = block['ros__parameters']
        if params is None:
            continue
        if not isinstance(params, dict):
            raise ConfigError(f'{path}: section {section!r}: ros__parameters must be a mapping '
                              f'of parameter: value, found {type(params).__name__}')
        for name, value in params.items():
            param = BY_NAME.get(name) if isinstance(name, str) else None
            if param is None:
                raise ConfigError(f'{path}: unknown parameter {str(name)[:80]!r} in '
                                  f'{section!r}')
            if section != SHARED and param.section != section:
                raise ConfigError(f'{path}: parameter {name!r} belongs in section '
                                  f'{param.section!r}, not {section!r}')
            values[name] = value
    try:
        return validate(values)
    except ConfigError as exc:
        raise ConfigError(f'{path}: {exc}') from None


def resolve(path=None, overrides=None):
    """Return every effective parameter: defaults, then the YAML file, then overrides."""
    values = defaults()
    if path is not None:
        values.update(load_yaml(path))
    if overrides:
        values.update(validate(dict(overrides)))
    validate(values)
    return values


def to_yaml_document(values=None):
    """Return the params-file document (dict) for ``values`` (defaults when None)."""
    values = {**defaults(), **(values or {})}
    return {SHARED: {'ros__parameters': {p.name: values[p.name] for p in _ordered()}}}


def _ordered():
    return [p for section in SECTIONS for p in PARAMS if p.section == section]


READERS = {SHARED: 'every node', LAUNCHER: 'the launcher and the headless runner',
           SCENE_BUILD: 'viscover scene build / synth / fetch'}


def render_yaml(values=None):
    """Return the params file as text, each value with its unit and range as a comment."""
    values = {**defaults(), **(values or {})}
    lines = ['# viscover parameters, all in one /** section: every node reads the ones it has and',
             '# ignores the others, so that `--ros-args -p name:=value` (given after this file)',
             '# overrides any of them for any node (rcl would rank a per-node section above -p).',
             '# "live": may change in a running node (ros2 param set); the others are read-only.',
             '# Generated from viscover_ros/core/params.py; `viscover params --format yaml` '
             'prints it.',
             f'{SHARED}:', '  ros__parameters:']
    for section in SECTIONS:
        block = [p for p in PARAMS if p.section == section]
        if not block:
            continue
        lines.append(f'    # --- {READERS.get(section, section)} ---')
        for p in block:
            value = yamlio.dump(values[p.name], default_flow_style=True).strip()
            if value.endswith('\n...'):
                value = value[:-4].strip()
            value = value.removesuffix('...').strip()
            unit = f' [{p.unit}]' if p.unit else ''
            live = '; live' if p.live else ''
            lines.append(f'    {p.name}: {value}  # {p.description}{unit}; {p.range_text()}'
                         f'{live}')
    return '\n'.join(lines) + '\n'


def markdown_table():
    """Return the parameter table of docs/ros-interface.md (Markdown) generated from the schema."""
    rows = ['| parameter | read by | default | unit | allowed | live | meaning |',
            '|---|---|---|---|---|---|---|']
    for p in PARAMS:
        default = repr(p.default) if isinstance(p.default, str) else (
            str(p.default).lower() if isinstance(p.default, bool) else _fmt_default(p.default))
        who = 'all nodes' if p.section == SHARED else f'`{p.section}`'
        rows.append(f'| `{p.name}` | {who} | {default} | {p.unit} | '
                    f'{p.range_text()} | {"yes" if p.live else ""} | {p.description} |')
    return '\n'.join(rows)


def _fmt_default(x):
    return f'{x:g}' if isinstance(x, float) else str(x)
