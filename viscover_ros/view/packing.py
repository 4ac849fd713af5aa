"""The page's numeric arrays packed into one blob, and the timelines and team packed into it.

A Blob is the arrays one after the other (8-byte aligned, little endian, optionally
byte-shuffled), each described to the page by {o: byte offset, n: length, t: kind, s:
shuffled}; assets/viewer.js reads them back. A timeline (sim.timeline.Timeline) travels as
its counts per step and its voxels, first steps and changes, the voxels sorted by first step
and the changes of a frame by slot, both stored as differences within their runs
(``group_deltas``): ascending runs become small numbers, which gzip squeezes.
"""

import gzip

import numpy as np


class Blob:
    """Numeric arrays packed one after the other (8-byte aligned), described for the page.

    Multi-byte arrays can be stored byte-shuffled (all first bytes, then all second bytes, ...,
    as blosc does): the high bytes of small integers are then long runs of zeros, which gzip
    squeezes to nothing.
    """

    TYPES = {'u1': np.uint8, 'u2': np.uint16, 'u4': np.uint32, 'i1': np.int8,
             'f4': np.float32}

    def __init__(self):
        self.parts = []
        self.size = 0

    def add(self, array, kind, shuffle=False):
        """Append ``array`` as ``kind`` (u1, u2, u4, i1, f4; little endian); return its
        descriptor {o: byte offset, n: length, t: kind, s: byte-shuffled}."""
        src = np.asarray(array).ravel()
        if kind.startswith('u') and src.size and (
                src.min() < 0 or src.max() > np.iinfo(self.TYPES[kind]).max):
            raise ValueError(f'array of {src.min()}..{src.max()} does not fit {kind}')
        data = np.ascontiguousarray(src, dtype=np.dtype(self.TYPES[kind]).newbyteorder('<'))
        raw = data.view(np.uint8).reshape(-1, data.itemsize)
        raw = (raw.T if shuffle else raw).tobytes()
        desc = {'o': self.size, 'n': int(data.size), 't': kind, 's': bool(shuffle)}
        pad = (-len(raw)) % 8
        self.parts.append(raw + b'\0' * pad)
        self.size += len(raw) + pad
        return desc

    def packed(self):
        """Return the gzip-compressed bytes (deterministic: no timestamp)."""
        return gzip.compress(b''.join(self.parts), compresslevel=6, mtime=0)


def uint_kind(values):
    """Return the smallest unsigned kind that holds ``values`` (>= 0)."""
    top = int(np.max(values)) if len(values) else 0
    return 'u1' if top < 2**8 else 'u2' if top < 2**16 else 'u4'


def group_deltas(values, starts):
    """Return values (M,) as differences from the previous value, restarting (the value
    itself) where ``starts`` (M,) bool is set: ascending runs become small numbers."""
    values = np.asarray(values, dtype=np.int64)
    out = values.copy()
    out[1:] -= values[:-1]
    out[np.asarray(starts, dtype=bool)] = values[np.asarray(starts, dtype=bool)]
    return out


def pack_timeline(timeline, blob):
    """Pack a Timeline's arrays into ``blob``; return (its JSON description, {name: array
    descriptor}): observed, full, mean_coverage (K+1,), voxel_delta, first, first_psi (S,),
    frame_end (G,), change_offsets (G+1,), change_slot_delta, change_psi (M,)."""
    first = timeline.first
    voxel_delta = group_deltas(timeline.voxel, np.r_[True, first[1:] != first[:-1]][:len(first)])
    frame_start = np.zeros(len(timeline.change_slot), dtype=bool)
    starts = timeline.change_offsets[:-1]
    frame_start[starts[starts < len(frame_start)]] = True
    slot_delta = group_deltas(timeline.change_slot, frame_start)
    arrays = {
        'observed': blob.add(timeline.observed, 'u4', shuffle=True),
        'full': blob.add(timeline.full, 'u4', shuffle=True),
        'mean_coverage': blob.add(timeline.mean_coverage, 'f4', shuffle=True),
        'voxel_delta': blob.add(voxel_delta, 'u4', shuffle=True),
        'first': blob.add(first, uint_kind(first), shuffle=True),
        'first_psi': blob.add(timeline.first_psi, 'u1'),
        'frame_end': blob.add(timeline.frame_end, 'u4', shuffle=True),
        'change_offsets': blob.add(timeline.change_offsets, 'u4', shuffle=True),
        'change_slot_delta': blob.add(slot_delta, uint_kind(slot_delta), shuffle=True),
        'change_psi': blob.add(timeline.change_psi, 'u1'),
    }
    meta = {'steps': timeline.steps, 'level': timeline.level, 'size': timeline.size,
            'origin': timeline.origin.tolist(), 'dims': list(timeline.dims),
            'voxels': int(len(timeline.voxel)), 'frames': int(len(timeline.frame_end)),
            'changes': int(len(timeline.change_slot))}
    return meta, arrays


def pack_team(team, blob):
    """Pack a view.team.TeamView into ``blob``; return its JSON part (None for no team).

    maps: per robot its timeline (pack_timeline) and held_step (J,); radio_xy (K+1, R, 2)
    [m] and radio_placed (K+1, R) of each robot at each step; the contact pairs of step k are
    contact_pair[contact_offsets[k]:contact_offsets[k + 1]], each a * R + b (a < b).
    """
    if team is None:
        return None
    robots = team.positions.shape[1]
    maps = []
    for robot, (timeline, held) in sorted(team.maps.items()):
        meta, arrays = pack_timeline(timeline, blob)
        arrays['held_step'] = blob.add(held, 'u4', shuffle=True)
        maps.append({'robot': int(robot), 'views': int(len(held)), 'timeline': meta,
                     'arrays': arrays})
    pairs = np.array([a * robots + b for step in team.contacts for a, b in step],
                     dtype=np.int64)
    offsets = np.r_[0, np.cumsum([len(step) for step in team.contacts])]
    return {
        'maps': maps,
        'radio': {'range_m': team.radio.range_m, 'blocking': team.radio.blocking,
                  'loss': team.radio.loss, 'latency': team.radio.latency,
                  'bandwidth': team.radio.bandwidth},
        'position_source': team.position_source,
        'arrays': {'radio_xy': blob.add(team.positions, 'f4', shuffle=True),
                   'radio_placed': blob.add(team.placed, 'u1'),
                   'contact_offsets': blob.add(offsets, 'u4', shuffle=True),
                   'contact_pair': blob.add(pairs, uint_kind(pairs))},
    }
