# Navigation status of one simulated robot (diffdrive_sim).
uint8 IDLE=0
uint8 ACTIVE=1
uint8 SUCCEEDED=2
uint8 REJECTED=3                  # the goal is not reachable on the occupancy grid
uint8 ABORTED=4                   # bumped, battery spent, or preempted
std_msgs/Header header
uint8 status
string message
bool arrived                      # the robot stopped at the end of a motion (reached, bumped, battery); false when preempted or rejected
uint32 goal_seq                   # how many goals this robot has received
geometry_msgs/PoseStamped goal
geometry_msgs/Pose pose           # true pose (map frame) when the status was published
geometry_msgs/Pose estimate       # the robot's localisation estimate (map frame): what it plans from
float64 distance_m                # odometer: true distance travelled [m]
float64 turning_rad               # true turning [rad]
