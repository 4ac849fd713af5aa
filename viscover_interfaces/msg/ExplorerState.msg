# An explorer's state (robot_<i>/explorer_state, reliable, transient local), repeated every
# heartbeat_period as its sign of life: "running; observations N", then
# "stopped: <why>; observations N".
uint32 robot_id
string state
Signature signature                       # by the robot's key
