# The team's coverage metrics (SPEC.md, Metrics) on the fused map, and the controller's counters.
std_msgs/Header header
string strategy
uint32 voxels_observed            # |F u E|
uint32 voxels_full                # |F|
uint32 voxels_empty               # |E|
float64 distance_m                # team distance [m]
float64 voxels_per_metre          # NaN before the first metre
float64 mean_coverage             # mean psi over F, NaN when F is empty
float64 coverage_deviation        # |mean_coverage - LimCov|
uint32 rotations
uint32 voxels_above_terrain       # F u E without the voxel centres below the terrain (core.metrics)
float64 energy_m                  # battery spent by the team: distance + turn_energy x turning [m]
float64 voxels_per_energy         # voxels_observed / energy_m, NaN before any
float64 turning_rad               # team turning [rad]
uint32 observations_fused
uint32 observations_dropped       # malformed, empty, non-finite, unknown robot, outside the scene
uint32 observations_missed        # gaps in the robots' step counters: sent but never received
uint32 points_dropped             # points removed from accepted observations (outside the grid)
uint32 requests
uint32 requests_rejected
float64 fusion_lag_max_s          # largest (receive time - stamp) of the observations fused since the last stats
float64 fused_points_per_s        # points fused per second since the last stats
uint32 restored_observations      # observations restored from the checkpoint at start (0: fresh start)
bool signing                      # the team's traffic is signed (parameter signing)
uint32 untrusted                  # messages dropped as not signed by a key of the team (all streams)
string[] untrusted_kinds          # "<stream> <reason>", e.g. "next_goal bad_signature" (ros/signing.py)
uint32[] untrusted_counts         # messages dropped for each of untrusted_kinds
bool final                        # the controller's last stats (at its shutdown, after its final metrics.json)
RobotStats[] robots
