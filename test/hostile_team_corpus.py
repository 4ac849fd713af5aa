"""The hostile team corpus: what an outsider on the ROS domain sends to a signed team.

Each case names what it sends and what the team must make of it: the (stream, reason) the
coverage controller counts it under in metrics.json "untrusted" (ros/signing.py), or, for what
goes to another node, the answer the outsider must get. test/hostile_peer.py sends them, round
after round, during a real launch; test/test_hostile_peer.py checks that every case was
refused and that the team's map, metrics and batteries equal the same seed's without it.
"""

from dataclasses import dataclass


@dataclass(frozen=True)
class Case:
    """name: what it is; kind: how hostile_peer.py sends it; counted: the (stream, reason) of
    metrics.json "untrusted" it lands in (None: not the controller's to count); refused: a
    word the answer of a service call must carry (None: no answer); logged: (log file of the
    launch, what it must say), for what only a robot's node sees."""

    name: str
    kind: str
    counted: tuple | None = None
    refused: str | None = None
    logged: tuple | None = None


CASES = (
    # views: the controller fuses only what the robot's own key signed, once
    Case('unsigned view posing as robot 0', 'obs_unsigned', ('observation', 'unsigned')),
    Case('view signed with a key not of the team', 'obs_wrong_key',
         ('observation', 'bad_signature')),
    Case("robot 0's real view sent again", 'obs_replay', ('observation', 'replayed')),
    Case("robot 0's real view with robot_id 1", 'obs_foreign_id',
         ('observation', 'bad_signature')),
    Case("robot 0's real view with one point moved", 'obs_tampered',
         ('observation', 'bad_signature')),
    Case("robot 0's real view with its step moved ahead", 'obs_step_ahead',
         ('observation', 'bad_signature')),
    Case('unsigned 200,000-point cloud posing as robot 0', 'obs_huge',
         ('observation', 'unsigned')),
    Case('view with a random signature and a timestamp far ahead', 'obs_far_future',
         ('observation', 'bad_signature')),
    # requests: no goal, no stop, no join without the robot's key
    Case("unsigned 'stopped: battery' on robot 0's own next_goal", 'goal_stop_unsigned',
         ('next_goal', 'unsigned'), 'refused: unsigned'),
    Case('next_goal signed with a key not of the team', 'goal_wrong_key',
         ('next_goal', 'bad_signature'), 'refused: bad_signature'),
    Case('a flood of next_goal requests from robots 2..41', 'goal_flood',
         ('next_goal', 'unsigned'), 'refused: unsigned'),
    # explorer states: no robot stopped or brought back by a stranger
    Case("unsigned 'stopped: battery' state of robot 0", 'state_unsigned',
         ('state', 'unsigned')),
    Case("robot 0's real state sent again", 'state_replay', ('state', 'replayed')),
    Case('state signed with a key not of the team', 'state_wrong_key',
         ('state', 'bad_signature')),
    # to the robot's nodes
    Case('forged acknowledgement of every view of robot 0 (camera_sim would forget them)',
         'ack_forged', logged=('camera_sim.log', 'not signed by the controller: ignored')),
    Case("unsigned stop request to robot 0's explorer", 'stop_unsigned', None, 'refused',
         ('robot_0_explorer.log', 'stop request refused: unsigned')),
    Case("set_parameters of the controller's alpha, strategy and max_robots", 'set_parameters',
         None, 'signing is on'),
    Case("set_parameters of robot 0's simulator's sim_rate and noise", 'set_parameters_sim',
         None, 'signing is on'),
    Case("set_parameters_signed of the controller's alpha, signed with a key not of the team",
         'set_parameters_forged', None, 'bad_signature'),
    # lifecycle transitions: no node deactivated, cleaned up or shut down by a stranger
    # (ChangeState's answer has no message: refused is its success false, and the node says why)
    Case('unsigned change_state deactivate of the controller and of a simulator',
         'lifecycle_unsigned', None, '',
         ('coverage_controller.log', 'change_state (deactivate) refused: signing is on')),
    Case('change_state_signed shutdown of the controller, signed with a key not of the team',
         'lifecycle_forged', None, 'refused: bad_signature'),
    # to the launcher: a forged full disk would end the run (the team's equality shows it ran on)
    Case("unsigned 'No space left on device' naming the run's checkpoint", 'storage_forged'),
)
