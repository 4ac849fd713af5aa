# One robot as the coverage controller sees it.
uint32 robot_id
bool lost                         # silent for robot_timeout, or its explorer left the graph
bool finished                     # its explorer stopped normally (explorer_state)
float64 distance_m                # odometer reported with its last observation [m]
uint32 observations               # observations fused
uint32 requests                   # next_goal requests answered
uint32 rotations                  # goals that changed its principal heading
uint32 blacklisted                # goals blacklisted for it
string state                      # the explorer's last state: running, stopped: <why>
