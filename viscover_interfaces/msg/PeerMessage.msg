# What a robot of a decentralised team tells its peers (core/peers.py; the bytes are
# core/peer_codec.py's): published on robot_<i>/peers/out; radio_sim (simulated robots) or the
# network (real robots) carries it to robot_<j>/peers/in. Best effort and volatile, as a lossy
# radio: what is lost is asked for again when the robots next hear each other.
std_msgs/Header header            # stamp: when it was sent
uint32 sender                     # the robot that sent it
int32 receiver                    # the one robot a sync is for; -1: every peer that hears it
string kind                       # view, intent, sync or summary (a heartbeat)
uint8[] views                     # the encoded views, each after its length (uint32 LE)
uint8[] summary                   # which views the sender holds (encode_summary)
uint8[] intent                    # the sender's goal (encode_intent), or empty
Signature signature               # by the sender's key
