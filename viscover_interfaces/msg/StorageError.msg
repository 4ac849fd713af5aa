# A file a node could not write (/storage_errors, reliable, transient local; ros/storage.py): the
# launcher ends the run in order and names the path. Signed, as the team's traffic is: an
# outsider's line would otherwise stop the run.
int32 robot_id                            # whose key signed it: the robot's (an explorer), -1 the team's (the controller, the recorder)
string line                               # "<path>: <strerror> (<node>: <what it means>)"
Signature signature
