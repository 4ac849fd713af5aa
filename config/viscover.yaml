# viscover parameters, all in one /** section: every node reads the ones it has and
# ignores the others, so that `--ros-args -p name:=value` (given after this file)
# overrides any of them for any node (rcl would rank a per-node section above -p).
# "live": may change in a running node (ros2 param set); the others are read-only.
# Generated from viscover_ros/core/params.py; `viscover params --format yaml` prints it.
/**:
  ros__parameters:
    # --- every node ---
    scene: piazza  # scene bundle: a folder, or a name looked up in ./maps/ and then in the installed share/viscover_ros/maps/; up to 4096 characters
    robots: 2  # robots of the initial team (ids 0..robots-1; others may join up to max_robots) [robots]; [1, 256]
    robot_id: 0  # id of the robot a per-robot node serves (diffdrive_sim, explorer); [0, 255]
    seed: 0  # seed of every random generator of the run; [0, 2147483647]
    fov_deg: 30.0  # camera field of view, full cone angle (eq. 4) [deg]; (0, 180)
    delta_min: 1.0  # focus limit: nearer points are not seen (eq. 6) [m]; [0, inf)
    delta_max: 30.0  # resolution limit: farther points are not seen (eq. 5) [m]; (0, inf)
    camera_height: 1.5  # optical centre height above the ground plane z = 0 [m]; (0, inf)
    occlusion: false  # hide points behind occupied voxels (an extension; the paper has no occlusion); true or false
    occlusion_min_points: 2  # scene points a voxel must hold to block the view when occlusion is on [points]; [1, inf)
    map_frame: map  # frame id of the map (world) frame; a frame id: [A-Za-z_][A-Za-z0-9_]* tokens joined by /
    frame_prefix: ''  # prefix of a robot's own frames (empty: from the namespace, /robot_0 gives robot_0/); '' or frame-id tokens each ending in /
    odom_frame: odom  # frame id of a robot's odometry frame (after the prefix); a frame id: [A-Za-z_][A-Za-z0-9_]* tokens joined by /
    base_frame: base_link  # frame id of a robot's body (after the prefix); a frame id: [A-Za-z_][A-Za-z0-9_]* tokens joined by /
    camera_frame: camera_link  # frame id of the camera body, x forward (REP 103; after the prefix); a frame id: [A-Za-z_][A-Za-z0-9_]* tokens joined by /
    optical_frame: camera_optical_frame  # frame id of the camera optical frame, z forward, x right, y down (after the prefix); a frame id: [A-Za-z_][A-Za-z0-9_]* tokens joined by /
    truth_frame: ground_truth/base_link  # frame id of a simulated robot's true body pose, a child of map_frame beside the odom -> base_link tree of its belief (after the prefix); a frame id: [A-Za-z_][A-Za-z0-9_]* tokens joined by /
    max_travel: 100.0  # battery of each robot, in metres of straight driving (turning spends it too: turn_energy) [m]; (0, inf)
    turn_energy: 0.25  # battery spent per radian turned (differential drive: each wheel of a robot of track b rolls b/2 per radian turned in place; 0.25 = a 0.5 m track) [m/rad]; [0, inf)
    max_robots: 64  # most robots the controller and the camera serve at once: robots beyond the initial team join on their first request or view up to this many [robots]; [1, 256]; live
    signing: true  # sign the team's traffic (observations and their acknowledgements, next_goal requests and answers, explorer states, stop requests) and drop what is not signed by a key of the team; with it the managed nodes take parameter changes and lifecycle transitions only signed (set_parameters_signed, change_state_signed; docs/design.md, "Signed team traffic"); true or false
    key_file: ''  # key file (viscover keys; viscover launch makes them): the team key for the coverage_controller and camera_sim, the robot's own for its explorer and observation_adapter; up to 4096 characters
    signing_window: 60.0  # signed messages older than this are refused as stale (a replay to a restarted node); the team's clocks must agree within it [s]; (0, inf)
    autostart: true  # the managed nodes (coverage_controller, camera_sim, diffdrive_sim) configure and activate themselves as they start; false: they wait unconfigured for a lifecycle manager (viscover launch sets it false and starts lifecycle_manager; ros/lifecycle.py); true or false
    observation_window: 16  # observation senders (camera_sim, observation_adapter): unacknowledged observations kept per robot for resending; a view waits (back-pressure) while this many are unacknowledged [messages]; [1, 1000]
    observation_resend: 5.0  # observation senders: an observation the controller has not acknowledged for this long is sent again, the wait doubling with each send up to 8 times this (one it reports missing is resent at once) [s]; (0, inf); live
    team_mode: central  # central: one coverage controller fuses every robot's views and decides for all; decentralised: each robot keeps its own map and planner and exchanges views and goals with the peers its radio reaches (strategy coordinated, or coordinated_plus to share goals as reservations; docs/design.md, "Decentralised coverage"); one of central, decentralised
    # --- coverage_controller ---
    strategy: coordinated  # goal selection strategy (a running controller switches to uncoordinated only if it started so); one of coordinated, uncoordinated, random, random_heading, coordinated_plus; live
    alpha: 15.0  # reward weight of the utility alpha * rew - moveCost (eq. 14); with reward_scale view, what a view of only unseen voxels is worth in metres of travel [m]; [0, inf); live
    negative_utility: move  # when every candidate's utility is negative (nothing is worth its move): move (the argmax regardless, the paper's greedy rule: under Stage's model the cheapest move is a turn in place, a new view for turn_energy), stop (weigh every free cell of the map instead of the local grid, take the best there if it is worth its move, else end the robot's run, stop reason no_gain) or reward (the same, but instead of stopping take the candidate of the most reward on the map, cost aside, while any has some); one of move, stop, reward; live
    reward_scale: view  # unit of rew in the utility: view (rew / (lim_cov x voxels in a view), so a view of only unseen voxels is worth 1 whatever the voxel size) or voxels (the plain sum of eq. 12, SPEC.md); one of view, voxels; live
    lim_cov: 0.5  # expected coverage of a new observation, LimCov (eq. 11); (0, 1]; live
    local_grid_cells: 21  # side of the square local grid of candidate cells (odd) [cells]; [1, 100001]; live
    candidates: local  # candidate cells: the paper's local grid, or every free cell of the map; one of local, map; live
    move_cost: straight  # travel part of moveCost: straight line (paper) or path length on the grid; one of straight, path; live
    rotation_cost: 1.0  # moveCost of a 180 degree turn (SPEC: 1 m, as the paper defines alpha) [m/pi]; [0, inf); live
    reservation_timeout: 120.0  # coordinated_plus: a reservation with no observation after this long is dropped [s]; (0, inf); live
    robot_timeout: 30.0  # a robot whose explorer is silent (no heartbeat, no request) for this long is marked lost [s]; (0, inf); live
    stats_period: 1.0  # period of /coverage/stats and /coverage/voxels [s]; (0, inf); live
    checkpoint: ''  # fused-map checkpoint file, loaded at start when it exists (empty: none); up to 4096 characters
    checkpoint_every: 1  # a checkpoint is due after this many fused observations (and whenever a sender waits for an acknowledgement, and at shutdown); see checkpoint_period [observations]; [1, inf); live
    checkpoint_period: 0.5  # a checkpoint due after fusions is written at most this often, in a background thread; a robot that stops, is lost or comes back is written at once. Observations are acknowledged to their senders once in a written checkpoint [s]; [0, inf); live
    cpu_affinity: ''  # CPUs the controller's process runs on, as taskset -c writes them (1, 0,2-3; empty: wherever the system runs it); viscover launch then keeps the rest of the graph off them, so that the controller never waits for the simulated team's CPU; up to 4096 characters
    run_dir: ''  # folder for metrics.json, observations.csv and decisions.csv, brought up to date every stats_period (rows appended) (empty: none); up to 4096 characters
    observation_wait: 3.0  # a next_goal request waits this long for the robot's latest observation to be fused [s]; [0, inf); live
    roles: area  # each robot's role, comma-separated, taken in turn (robot i the (i mod k)-th of k): area: eq. 13's gain, unseen voxels and the coverage of seen ones (the paper's); quality: the coverage of voxels already seen only, towards lim_cov (surfaces seen from one side), a mixed team with area; up to 4096 characters
    # --- camera_sim ---
    observe_on_arrival: false  # also observe when a robot reports an arrival on nav_status (for goals not sent by an explorer, which asks for its views itself); true or false; live
    observation_history: 10  # observations kept for late or restarted subscribers (transient local depth) [messages]; [1, 1000]
    camera_output: observations  # observations: publish Observation and serve robot_<i>/observe; features: publish what each camera sees as robot_<i>/features (PointCloud2 in its optical frame) for an observation_adapter, as a real camera would; one of observations, features
    features_rate: 2.0  # camera_output features: clouds per second per robot [Hz]; (0, 100]; live
    camera_robots: ''  # robots this camera serves, as ids and ranges (3, 0-3; empty: the team, 0..robots-1 and those that join up to max_robots); a decentralised team's launch gives each robot (or each container's robots) a camera of its own; up to 4096 characters
    step_dir: ''  # folder where the camera keeps each robot's next view step and the views it sent that are not acknowledged yet (robot_<i>/camera_step.json, written before the view is sent) so that a restarted camera goes on from that step and sends those views again (empty: steps kept in memory only, across a lifecycle cleanup); up to 4096 characters
    # --- diffdrive_sim ---
    start_x: 0.0  # start position x in the map frame [m]; any
    start_y: 0.0  # start position y in the map frame [m]; any
    start_yaw: 0.0  # start heading in the map frame [rad]; any
    max_linear_speed: 1.0  # linear velocity limit (from the next goal on) [m/s]; (0, inf); live
    max_angular_speed: 1.0  # angular velocity limit (from the next goal on) [rad/s]; (0, inf); live
    max_linear_accel: 1.0  # linear acceleration limit (from the next goal on) [m/s^2]; (0, inf); live
    max_angular_accel: 2.0  # angular acceleration limit (from the next goal on) [rad/s^2]; (0, inf); live
    odom_alpha1: 0.2  # odometry noise of rotation from rotation (amcl alpha1; the paper: 0.2, read as odom_alpha_reading says), drawn per control step [rad^2/rad^2]; [0, inf); live
    odom_alpha2: 0.2  # odometry noise of rotation from translation (amcl alpha2) [rad^2/m^2]; [0, inf); live
    odom_alpha3: 0.2  # odometry noise of translation from translation (amcl alpha3) [m^2/m^2]; [0, inf); live
    odom_alpha4: 0.2  # odometry noise of translation from rotation (amcl alpha4) [m^2/rad^2]; [0, inf); live
    odom_alpha_reading: variance  # how the alphas make the noise: variance (sd = sqrt(a1 rot^2 + a2 trans^2), as nav2 and ROS 1 amcl diff-corrected read them: the paper says variance), sd (sd = a1 |rot| + a2 |trans|, viscover before) or ros1_diff (sd = a1 rot^2 + a2 trans^2, ROS 1 amcl diff); units as for variance; one of variance, sd, ros1_diff; live
    odom_error_model: stage  # where the odometry error goes: stage (the body moves as commanded, the odometry reading carries the error, as in Stage 2D) or executed (the body executes the noisy motion, the odometry reports the commanded one: viscover before); one of stage, executed; live
    sim_rate: 1.0  # simulation speed factor (2 = twice real time) [x]; (0, inf); live
    update_rate: 20.0  # kinematics, odometry and /tf publishing rate (wall clock) [Hz]; (0, inf); live
    fault_stall_goal: 0  # fault injection: the robot freezes (stays ACTIVE) on this goal number (0: never) [goal]; [0, inf); live
    fault_reject_goal: 0  # fault injection: this goal number is rejected (navigate_to_pose answers not accepted; 0: never) [goal]; [0, inf); live
    localisation: amcl  # what the robot navigates on: amcl (a particle filter on the odometry and a simulated laser on the map, closed loop), exact (closed loop on the true pose) or open_loop (turn, drive, turn per route leg, no correction within a leg); one of amcl, exact, open_loop
    xy_goal_tolerance: 0.25  # a goal is reached when the estimate is this close to it (nav2 default; from the next goal on) [m]; (0, inf); live
    yaw_goal_tolerance: 0.25  # and its heading within this of the goal heading (nav2 default; from the next goal on) [rad]; (0, inf); live
    control_step: 0.5  # closed loop: the follower re-aims, and the odometry noise and the localisation update are applied, after each straight step of at most this length (from the next goal on) [m]; (0, inf); live
    particles: 300  # amcl: particles of the localisation filter [particles]; [10, 100000]
    laser_beams: 60  # amcl: laser beams used per update (nav2 amcl max_beams) [beams]; [1, 10000]
    laser_max_range: 30.0  # amcl: laser range; farther obstacles give no return [m]; (0, inf)
    laser_sigma_hit: 0.2  # amcl: std of a beam end point around the nearest obstacle, likelihood field model [m]; (0, inf)
    initial_pose_sd_xy: 0.1  # amcl: std of the initial position estimate around the start pose [m]; [0, inf)
    initial_pose_sd_yaw: 0.05  # amcl: std of the initial heading estimate around the start heading [rad]; [0, inf)
    # --- explorer ---
    max_steps: 1000  # safety limit on goals per robot (with turn_energy > 0 a 100 m battery allows at most about 510 goals, so it does not bind) [goals]; [1, inf); live
    stuck_timeout: 60.0  # a goal with no motion for this long (wall clock) is cancelled and blacklisted [s]; (0, inf); live
    request_log: ''  # CSV of every next_goal call (time, latency, success), written at exit (empty: none); up to 4096 characters
    request_timeout: 15.0  # wait for one service answer before retrying (above observation_wait) [s]; (0, inf); live
    in_process_navigation: true  # drive a simulator hosted in the same process (--robots-per-process) by direct calls instead of its navigate_to_pose action, which it still serves to every other client; true or false
    heartbeat_period: 1.0  # explorer_state is repeated this often, unless a next_goal request went out within it: the controller's sign that the explorer lives [s]; (0, inf); live
    # --- recorder ---
    bag_path: ''  # rosbag2 folder to write (must not exist); up to 4096 characters
    record_topics: ''  # comma-separated topic names to record (absolute, e.g. /map,/tf); a name may carry its type as /map=nav_msgs/msg/OccupancyGrid, else the type is discovered; up to 65536 characters
    # --- observation_adapter ---
    observe_timeout: 2.0  # observe waits this long for a features cloud taken after the request, and its transform [s]; (0, inf); live
    # --- foxglove_bridge ---
    foxglove_host: 127.0.0.1  # address the Foxglove WebSocket server binds (0.0.0.0: every interface); up to 4096 characters
    foxglove_port: 8765  # port of the Foxglove WebSocket server; [1, 65535]
    # --- lifecycle_manager ---
    managed_nodes: ''  # the managed nodes to bring up, fully qualified names separated by commas, in order (nav2's node_names); brought down in the reverse order; up to 1048576 characters
    bringup: true  # configure and activate managed_nodes at start (nav2's autostart); false: wait for a manage_nodes STARTUP; true or false
    lifecycle_check_period: 1.0  # how often the manager looks in the graph for each managed node (a new process is asked its state) and brings back up one that was restarted (unconfigured while the system is active) [s]; (0, inf)
    transition_timeout: 30.0  # how long one node's transition may take before the bring-up fails [s]; (0, inf)
    # --- radio_sim ---
    radio_range: 50.0  # decentralised: robots farther apart than this do not hear each other (0: none does, each robot alone; a range beyond the scene: unlimited) [m]; [0, inf)
    radio_blocking: false  # decentralised: an occupied cell of the map on the line between two robots blocks their radio; true or false
    radio_loss: 0.0  # decentralised: probability that a message is lost on its way to one peer; [0, 1)
    radio_latency: 0.0  # decentralised: delay of every message, on top of its transmission time [s]; [0, inf)
    radio_bandwidth: 0.0  # decentralised: what a robot's radio sends a second; its messages queue behind each other (0: unlimited) [bytes/s]; [0, inf)
    # --- the launcher and the headless runner ---
    start_area: centroid  # centre of the start area: centroid (of the free cells, the paper's centre of the map) or origin (the map origin: the centroid of the photographers' cameras); one of centroid, origin
    start_area_radius: 10.0  # robots start at random free cells within this distance of the start area's centre [m]; (0, inf)
    stuck_moves: 3  # headless episode: a robot whose goal this many moves in a row failed to get it closer is stuck, and the goal is blacklisted (0 disables) [moves]; [0, inf)
    progress_timeout: 60.0  # headless episode: a robot with no progress to its goal for this long (simulated time) is stuck, and the goal is blacklisted (0 disables) [s]; [0, inf)
    stuck_blacklist_radius: 2.0  # headless episode: a stuck robot's goal is blacklisted with the cells within this distance of it [m]; [0, inf)
    # --- viscover scene build / synth / fetch ---
    voxel_size: 1.0  # voxel edge s [m]; (0, inf)
    grid_offset: 0.0  # shift of the voxel lattice (and the occupancy cells) along x, y and z, in voxels: checks that a result does not hinge on where the lattice falls [voxels]; [0, 1)
    obstacle_min_z: 0.3  # lowest height that counts as an obstacle [m]; any
    obstacle_max_z: 2.0  # highest height that counts as an obstacle [m]; any
    occupied_threshold: 1  # a cell is occupied when its obstacle band holds more than this many points (footnote 6) [points]; [0, inf)
    inflate_radius: 0.0  # grow occupied cells by this radius (robot footprint) [m]; [0, inf)
    outlier_neighbors: 20  # statistical outlier removal: neighbours considered (0 disables) [points]; [0, inf)
    outlier_std_ratio: 2.0  # statistical outlier removal: drop points this many std beyond the mean distance; (0, inf)
    crop_percentile: 99.0  # keep points within this percentile of horizontal distance from the cameras [%]; (0, 100]
    ground_percentile: 5.0  # ground height = this percentile of point heights under the cameras [%]; [0, 100]
