"""Signed team traffic in a node: its messages signed and checked (util/signing.py's scheme).

A message type that is signed has a ``signature`` field (viscover_interfaces/Signature): its
MAC covers every other field, in a canonical encoding (``_payload``), and for a service answer
also the request's MAC (``bind``), so that an answer fits its own request only.
Streams, one per kind of message and robot, each with its own run of timestamps:

    observation  Observation, signed by the robot's camera (camera_sim, observation_adapter)
    ack          ObservationAck, by the controller (with the robot's key)
    next_goal    NextGoal requests, by the robot's explorer
    answer       NextGoal answers, by the controller (with the robot's key, bound to the request)
    state        ExplorerState, by the robot's explorer
    stop         Stop requests, by the launcher (with the robot's key)
    lifecycle    SignedChangeState requests, by the lifecycle manager (the team key)
    parameters   SignedSetParameters requests, by a holder of the team key (the Foxglove bridge)

``TeamSigning.from_params`` reads parameters signing, key_file and signing_window: with signing
on and no key file it is a configuration error (the node does not start); with signing off
``sign`` leaves messages unsigned and ``check`` takes everything. A check's refusals are counted
by (stream, reason) in ``refused``.
"""

import re
import struct
import threading

import numpy as np

from viscover_interfaces.msg import Signature
from viscover_ros.util import keys, signing
from viscover_ros.util.errors import ConfigError

OBSERVATION, ACK, NEXT_GOAL, ANSWER, STATE, STOP, LIFECYCLE, PARAMETERS = (
    'observation', 'ack', 'next_goal', 'answer', 'state', 'stop', 'lifecycle', 'parameters')
NOT_SIGNED = 'signing is on and key_file is empty: make the keys with `viscover keys` (or start ' \
             'the team with viscover launch, which makes them) or set signing:=false'


_PRIMITIVES = {'boolean': '?', 'octet': 'B', 'char': 'B', 'uint8': 'B', 'int8': 'b',
               'uint16': 'H', 'int16': 'h', 'uint32': 'I', 'int32': 'i', 'uint64': 'Q',
               'int64': 'q', 'float': 'f', 'double': 'd'}
_SEQUENCE = re.compile(r'^sequence<([^,>]+)(?:, *\d+)?>$|^([^\[]+)\[\d*\]$')


def _value(kind, value, out):
    """Append to ``out`` the canonical bytes of ``value``, of ROS IDL type ``kind``."""
    code = _PRIMITIVES.get(kind)
    if code is not None:
        out.append(struct.pack('<' + code, value))
    elif kind == 'string' or kind.startswith('string<'):
        out.append(value.encode('utf-8'))
    else:
        seq = _SEQUENCE.match(kind)
        if seq is None:
            out.extend(_fields(value))
            return
        item = seq.group(1) or seq.group(2)
        code = _PRIMITIVES.get(item)
        out.append(struct.pack('<I', len(value)))
        if code in ('B', 'b') and not isinstance(value, (list, tuple)):
            out.append(value)  # a uint8 buffer (array, bytes, numpy): as it is, no copy
        elif code is not None:
            out.append(np.asarray(value, dtype='<' + code).tobytes())
        else:
            for v in value:
                _value(item, v, out)


def _fields(msg, skip=()):
    """Return the canonical parts of message ``msg``, its fields in order (not ``skip``)."""
    out = []
    for name, kind in msg.get_fields_and_field_types().items():
        if name not in skip:
            _value(kind, getattr(msg, name), out)
    return out


def _payload(msg, bind=b''):
    """Return what a signature of ``msg`` covers, as util.signing.mac takes it (parts, each
    length-prefixed there): every field but ``signature``, in order, primitives packed
    little-endian, strings as UTF-8, a uint8 sequence (a cloud's data) from its buffer; then
    ``bind``. Not the CDR bytes: rclpy's serialize_message leaves its alignment padding
    uninitialised, so the same message serialises differently in two processes."""
    return _fields(msg, ('signature',)) + [bytes(bind)]


class TeamSigning:
    """One node's signing (see the module). keyring: util.keys.Keyring or None (signing off);
    window [s]: the verifier's stale limit."""

    def __init__(self, keyring, window=signing.DEFAULT_WINDOW):
        self.keyring = keyring
        self.enabled = keyring is not None
        self.verifier = signing.Verifier(self._key, window) if self.enabled else None
        self.signers = {}  # robot -> Signer with its key
        self.refused = {}  # (stream, reason) -> messages refused
        self.lock = threading.Lock()

    @classmethod
    def from_params(cls, p):
        """Return the TeamSigning of a node's parameters (signing, key_file, signing_window);
        raise ConfigError when signing is on without a key file, or the file is bad."""
        if not p['signing']:
            return cls(None)
        if not p['key_file']:
            raise ConfigError(NOT_SIGNED)
        return cls(keys.load(p['key_file']), p['signing_window'])

    def _key(self, robot):
        return self.keyring.key_for(robot)

    def holds(self, robot):
        """Return True when this node can sign as ``robot`` (always with signing off)."""
        return not self.enabled or self.keyring.holds(robot)

    def _signer(self, robot):
        with self.lock:
            if robot not in self.signers:
                key = self._key(robot)
                if key is None:
                    raise ConfigError(f'{self.keyring.path}: holds no key of robot {robot}')
                self.signers[robot] = signing.Signer(key)
            return self.signers[robot]

    def sign(self, msg, robot, bind=b''):
        """Sign ``msg`` (it has a ``signature`` field) with ``robot``'s key, at a timestamp
        above every earlier one of this node for that robot; return it. A no-op with signing
        off."""
        if not self.enabled:
            return msg
        signer = self._signer(int(robot))
        stamp = signer.stamp()
        mac = signer.mac(_payload(msg, bind), stamp)
        msg.signature = Signature(timestamp=stamp, mac=list(mac))
        return msg

    def check(self, msg, stream, robot, bind=b''):
        """Return None when ``msg`` on ``stream``, naming ``robot``, is signed by that robot's
        key (and new), else the reason it is refused (util.signing.REASONS), counted."""
        if not self.enabled:
            return None
        sig = msg.signature
        why = self.verifier.check(stream, int(robot), int(sig.timestamp), bytes(sig.mac),
                                  _payload(msg, bind))
        if why is not None:
            with self.lock:
                self.refused[(stream, why)] = self.refused.get((stream, why), 0) + 1
        return why

    def counts(self):
        """Return {stream: {reason: messages refused}}."""
        with self.lock:
            out = {}
            for (stream, why), n in sorted(self.refused.items()):
                out.setdefault(stream, {})[why] = n
            return out


def mac_of(msg):
    """Return the MAC bytes of a signed message (a request an answer is bound to)."""
    return bytes(msg.signature.mac)
