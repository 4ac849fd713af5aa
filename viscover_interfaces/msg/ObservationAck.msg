# The coverage controller's acknowledgement of one robot's observations (issue [7]): what it
# holds for good (fused or dropped, and in its checkpoint when it keeps one), so that the sender
# may forget those and resend the missing ones.
std_msgs/Header header            # stamp: when it was sent; frame_id: the map frame
uint32 robot_id
uint32 next_step                  # every step below this one is held
uint32 received_until             # no step at or above this one was received
uint32[] missing                  # the steps in [next_step, received_until) never received
Signature signature               # by the controller, with the robot's key
