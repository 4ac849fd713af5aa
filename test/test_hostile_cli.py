"""Every subcommand against a corpus of hostile arguments and files: exit 0, or one line and
exit 2; never a traceback; nothing half-written.

The corpus is built generically: each subcommand declares its argument slots (an output
folder, an output file, an input file, a parameters file, a --set value, a number option), and
each slot kind has its hostile values (paths that are files, folders, missing, read-only, on a
full or a busy file system, the current folder; YAML of every wrong shape; numbers in every
notation). Each case runs the CLI in-process (test/helpers.py run_cli) inside a sandbox whose
every entry is recorded (path, size, mtime) before and compared after: an error changes
nothing, a success adds only its own output. Values that are valid are expected to succeed
(exit 0), the others to fail (exit 2), so a value wrongly accepted fails too. The read-only,
full and busy destinations are tmpfs mounts made for the module (root only; skipped
otherwise) and unmounted at the end.

The costly subcommands (launch, bench, experiment, fetch) only get values that must be refused;
a guard fails the test if one of them gets as far as starting the graph, measuring or running a
sweep.
"""

import bz2
import contextlib
import errno
import os
from pathlib import Path
import shutil
import subprocess
import zlib

import corpus_report
import numpy as np
import pytest
import yaml

from helpers import crowded_bal, REPO, run_cli
from viscover_ros.util import atomic, yamlio

pytest_plugins = ['corpus_report']  # the corpus's line at the end of the session

PIAZZA = REPO / 'maps' / 'piazza'
OK, ERR = 'ok', 'error'
CHEAP_RUN = ('--robots', '1', '--set', 'max_travel=3')  # a headless run of a few tenths of a s


# ---------------------------------------------------------------------------- sandbox

def _mount(path, options):
    path.mkdir()
    done = subprocess.run(['mount', '-t', 'tmpfs', '-o', options, 'tmpfs', str(path)],
                          capture_output=True, timeout=30)
    return done.returncode == 0


def _fill(folder):
    """Fill a (small tmpfs) folder to its last byte."""
    try:
        with open(folder / 'filler', 'wb', buffering=0) as f:
            while True:
                f.write(b'\0' * 4096)
    except OSError as exc:
        assert exc.errno == errno.ENOSPC


def _bundle_variant(base, name, edit_scene=None, edit_map=None, points=None):
    folder = base / name
    shutil.copytree(PIAZZA, folder)
    if edit_scene:
        doc = yaml.safe_load((folder / 'scene.yaml').read_text())
        edit_scene(doc)
        (folder / 'scene.yaml').write_text(yaml.safe_dump(doc))
    if edit_map:
        doc = yaml.safe_load((folder / 'map.yaml').read_text())
        edit_map(doc)
        (folder / 'map.yaml').write_text(yaml.safe_dump(doc))
    if points is not None:
        np.save(folder / 'points.npy', points)
    return folder


def _set(path, value):
    def edit(doc):
        target = doc
        for key in path[:-1]:
            target = target[key]
        target[path[-1]] = value
    return edit


@pytest.fixture(scope='module')
def box(tmp_path_factory):
    """The sandbox: user files, hostile files, bundles, mounts; yields {name: Path}."""
    root = tmp_path_factory.mktemp('hostile')
    b = {'root': root}
    b['work'] = root / 'work'  # the current folder of every case (it holds a user's file)
    b['work'].mkdir()
    (b['work'] / 'keep.txt').write_text('mine\n')
    b['user'] = root / 'user'
    (b['user'] / 'sub').mkdir(parents=True)
    (b['user'] / 'thesis.txt').write_text('three years\n')
    b['userfile'] = root / 'userfile.txt'
    b['userfile'].write_text('my notes\n')
    mounted = []
    try:
        yield from _fill_box(b, root, mounted)
    finally:
        for m in mounted:
            subprocess.run(['umount', str(m)], capture_output=True, timeout=30)


def _fill_box(b, root, mounted):
    can_mount = os.geteuid() == 0 and shutil.which('mount')
    for name, options in (('ro', 'ro,size=64k'), ('full', 'size=64k'), ('busy', 'size=64k')):
        if can_mount and _mount(root / name, options):
            mounted.append(root / name)
            b[name] = root / name
    if 'full' in b:
        _fill(b['full'])
    if can_mount and _mount(root / 'robag', 'size=1m'):  # a cut bag on a read-only device
        mounted.append(root / 'robag')
        _write_bag(root / 'robag' / 'bag')
        (root / 'robag' / 'bag' / 'metadata.yaml').unlink()
        mcap = root / 'robag' / 'bag' / 'bag.mcap'
        os.truncate(mcap, mcap.stat().st_size - 1)  # every chunk whole: only writing fails
        if subprocess.run(['mount', '-o', 'remount,ro', str(root / 'robag')],
                          capture_output=True, timeout=30).returncode == 0:
            b['robag'] = root / 'robag' / 'bag'
    b['bal'] = root / 'square.txt'
    b['bal'].write_text(crowded_bal())
    b['bal_multi'] = root / 'square.txt.bz2'  # two concatenated streams, as pbzip2 writes
    text = crowded_bal().encode()
    b['bal_multi'].write_bytes(bz2.compress(text[:500]) + bz2.compress(text[500:]))
    b['bal_trailing'] = root / 'trailing.txt.bz2'
    b['bal_trailing'].write_bytes(bz2.compress(text) + b'garbage')
    b['ply_huge'] = root / 'huge.ply'
    rng = np.random.default_rng(0)
    with open(b['ply_huge'], 'w') as f:
        f.write('ply\nformat ascii 1.0\nelement vertex 50\nproperty float x\nproperty float y\n'
                'property float z\nend_header\n')
        for p in rng.uniform(-1e12, 1e12, (50, 3)):
            f.write(f'{p[0]:g} {p[1]:g} {p[2]:g}\n')
    b['bundle'] = shutil.copytree(PIAZZA, root / 'bundle')
    b['run'] = root / 'a_run'  # a real run folder, for `viscover view`
    assert run_cli(['run', '--scene', PIAZZA, *CHEAP_RUN, '--out', b['run']])[0] == 0
    b['runfolder'] = root / 'runfolder'
    b['runfolder'].mkdir()
    atomic.write_marker(b['runfolder'], 'run')
    b['user_png'] = root / 'figure.png'
    b['user_png'].write_bytes(b'\x89PNG mine')
    b['user_svg'] = root / 'drawing.png'  # its .svg is the user's
    (root / 'drawing.svg').write_text('<svg/>')
    b['folder_png'] = root / 'pictures.png'  # a folder called pictures.svg
    (root / 'pictures.svg').mkdir()
    pts = np.load(PIAZZA / 'points.npy')
    bad = root / 'bad_bundles'
    bad.mkdir()
    b['bad_bundles'] = {
        'zero_points': _bundle_variant(bad, 'zero_points', points=np.zeros((0, 3))),
        'dims_z': _bundle_variant(bad, 'dims_z', _set(['dims', 2], 2)),
        'origin': _bundle_variant(bad, 'origin', _set(['origin', 0], -50.0 + 1e6)),
        'dims_fraction': _bundle_variant(bad, 'dims_fraction', _set(['dims', 0], 88.7)),
        'dims_huge': _bundle_variant(bad, 'dims_huge', _set(['dims'], [10**7] * 3)),
        'dims_bool': _bundle_variant(bad, 'dims_bool', _set(['dims', 1], True)),
        'size_nan': _bundle_variant(bad, 'size_nan', _set(['voxel_size'], float('nan'))),
        'size_negative': _bundle_variant(bad, 'size_negative', _set(['voxel_size'], -1.0)),
        'count': _bundle_variant(bad, 'count', _set(['points'], 12)),
        'cameras_count': _bundle_variant(bad, 'cameras_count', _set(['cameras'], 3)),
        'map_resolution': _bundle_variant(bad, 'map_resolution', None,
                                          _set(['resolution'], 0.5)),
        'map_origin': _bundle_variant(bad, 'map_origin', None, _set(['origin', 0], 3.0)),
        'map_image_device': _bundle_variant(bad, 'map_image_device', None,
                                            _set(['image'], '/dev/zero')),
        'point_far': _bundle_variant(bad, 'point_far', points=np.vstack([pts, [[1e300, 0, 0]]])),
    }
    f = root / 'files'
    f.mkdir()
    files = {
        'empty': b'',
        'binary': bytes(range(256)) * 4,
        'non_utf8': b'/**:\n  ros__parameters:\n    scene: caf\xe9\n',
        'deep': ('a: ' + '[' * 10000 + ']' * 10000 + '\n').encode(),
        'deep_block': ''.join(' ' * i + 'k:\n' for i in range(0, 3000, 1)).encode(),
        'bomb': ('a: &a ["x","x","x","x","x","x","x","x","x"]\n' + ''.join(
            f'{chr(98 + i)}: &{chr(98 + i)} [' + ','.join([f'*{chr(97 + i)}'] * 9) + ']\n'
            for i in range(8))).encode(),
        'recursive': b'&a [*a]\n',
        'bad_syntax': b'/**:\n  ros__parameters:\n    alpha: [1\n',
        'tabs': b'/**:\n\tros__parameters:\n\t\talpha: 1\n',
        'top_list': b'- 1\n- 2\n',
        'top_scalar': b'42\n',
        'top_string': b'hello\n',
        'params_list': b'/**:\n  ros__parameters: [1, 2]\n',
        'params_string': b'/**:\n  ros__parameters: hello\n',
        'params_int': b'/**:\n  ros__parameters: 5\n',
        'section_list': b'/**:\n  - ros__parameters\n',
        'section_extra': b'/**:\n  ros__parameters: {}\n  other: 1\n',
        'unknown_section': b'/**/nosuchnode:\n  ros__parameters: {}\n',
        'unknown_param': b'/**:\n  ros__parameters:\n    alhpa: 1\n',
        # the old per-node layout: a node's section holds only that node's parameters
        'wrong_section': b'/**/explorer:\n  ros__parameters:\n    alpha: 1\n',
        'flat_any': b'/**:\n  ros__parameters:\n    alpha: 1.5\n',  # one /** holds any
        'value_list': b'/**/coverage_controller:\n  ros__parameters:\n    alpha: [1]\n',
        'value_map': b'/**/coverage_controller:\n  ros__parameters:\n    alpha: {a: 1}\n',
        'value_string': b'/**/coverage_controller:\n  ros__parameters:\n    alpha: "ten"\n',
        'value_huge_int': b'/**:\n  ros__parameters:\n    robots: 100000000000000000000\n',
        'value_octal_like': b'/**:\n  ros__parameters:\n    robots: 0o1000\n',
        'key_int': b'1: 2\n',
        'null_params': b'/**:\n  ros__parameters:\n',
        'valid_1e6': b'/**/coverage_controller:\n  ros__parameters:\n    alpha: 1e6\n',
        'valid': b'/**:\n  ros__parameters:\n    max_travel: 4.0\n',
        # experiment files of every wrong shape
        'exp_seeds_huge': (f'scenes: [{{name: p, bundle: {PIAZZA}}}]\nrobots: [1]\n'
                           f'seeds: 100000000000\nstrategies: [random]\n').encode(),
        'exp_seeds_float': (f'scenes: [{{name: p, bundle: {PIAZZA}}}]\nrobots: [1]\n'
                            f'seeds: 1.5\nstrategies: [random]\n').encode(),
        'exp_robots_huge': (f'scenes: [{{name: p, bundle: {PIAZZA}}}]\nrobots: [100000]\n'
                            f'seeds: 1\nstrategies: [random]\n').encode(),
        'exp_product': (f'scenes: [{{name: p, bundle: {PIAZZA}}}]\nrobots: '
                        f'{list(range(1, 257))}\nseeds: 1000\nstrategies: [random]\n').encode(),
        'exp_scenes_string': b'scenes: x\nrobots: [1]\nseeds: 1\nstrategies: [random]\n',
        'exp_scenes_map': b'scenes: {a: 1}\nrobots: [1]\nseeds: 1\nstrategies: [random]\n',
        'exp_strategies_int': (f'scenes: [{{name: p, bundle: {PIAZZA}}}]\nrobots: [1]\n'
                               f'seeds: 1\nstrategies: 5\n').encode(),
        'exp_ros_rate': (f'scenes: [{{name: p, bundle: {PIAZZA}}}]\nrobots: [1]\nseeds: 1\n'
                         f'strategies: [random]\nros: {{strategy: random, sim_rate: fast}}\n'
                         ).encode(),
        'exp_missing_scene': b'scenes: [{name: p, bundle: /nonexistent}]\nrobots: [1]\n'
                             b'seeds: 1\nstrategies: [random]\n',
        'exp_params_list': (f'scenes: [{{name: p, bundle: {PIAZZA}}}]\nrobots: [1]\nseeds: 1\n'
                            f'strategies: [random]\nparams: [1]\n').encode(),
    }
    b['files'] = {}
    for name, data in files.items():
        b['files'][name] = f / f'{name}.yaml'
        b['files'][name].write_bytes(data)
    b['files']['huge'] = f / 'huge.yaml'
    with open(b['files']['huge'], 'wb') as h:
        h.truncate(yamlio.MAX_BYTES + 1)  # sparse: costs no disk
    b['fifo'] = root / 'fifo'
    os.mkfifo(b['fifo'])
    b['results'] = root / 'results'  # a results folder without runs: plot stops at runs.csv
    b['results'].mkdir()
    atomic.write_marker(b['results'], 'results')
    (b['results'] / 'experiment.json').write_text('{}')
    b['bag'] = root / 'bag'
    _write_bag(b['bag'])
    b['bag_cut'] = root / 'bag_cut'
    _write_bag(b['bag_cut'])
    (b['bag_cut'] / 'metadata.yaml').unlink()
    mcap = b['bag_cut'] / 'bag_cut.mcap'
    os.truncate(mcap, mcap.stat().st_size - 1)
    b['garbage_bag'] = root / 'garbage_bag'
    b['garbage_bag'].mkdir()
    (b['garbage_bag'] / 'x.mcap').write_bytes(b'\x89MCAP0\r\n' + os.urandom(300))
    yield b


def _write_bag(folder):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_typestore, Stores

    store = get_typestore(Stores.ROS2_KILTED)
    String = store.types['std_msgs/msg/String']
    with Writer(folder, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection('/chatter', 'std_msgs/msg/String', typestore=store)
        for i in range(50):
            w.write(c, 1000 + i, store.serialize_cdr(String(data=f'm{i}'), String.__msgtype__))


# ------------------------------------------------------------------------- the corpus

def out_folders(b, case, kind):
    """(label, path or None when the sandbox lacks it, expected) of output folders."""
    in_place = kind in ('launch', 'results')  # an empty mount point is a fine place for these
    return [
        ('new', b['root'] / f'out_{case}' / 'deep' / 'x', OK),
        ('user_folder', b['user'], ERR),
        ('user_file', b['userfile'], ERR),
        ('through_file', b['userfile'] / 'x', ERR),
        ('read_only', b.get('ro') and b['ro'] / 'x', ERR),
        ('full', b.get('full') and b['full'] / 'x', ERR),
        ('busy', None if in_place else b.get('busy'), ERR),
        ('cwd', '.', ERR),
        ('parent_of_cwd', '..', ERR),
        ('device', '/dev/null', ERR),
        ('fifo', b['fifo'], ERR),
        ('empty_name', '', ERR),
        ('long_name', b['root'] / ('n' * 300), ERR),
        ('another_kind', b['runfolder'] if kind == 'scene' else b['bundle'], ERR),
    ]


def out_files(b, kind):
    if kind == 'view':  # an empty --out means the default page (RUN/view.html), not an error
        return [case for case in out_files(b, 'bench') if case[0] != 'empty_name']
    if kind == 'bench-plot':  # OUT.png writes OUT.png and OUT.svg
        return [('user_png', b['user_png'], ERR), ('user_svg', b['user_svg'], ERR),
                ('folder_png', b['folder_png'], ERR), ('empty_name', '', ERR),
                ('read_only', b.get('ro') and b['ro'] / 'x.png', ERR),
                ('full', b.get('full') and b['full'] / 'x.png', ERR),
                ('through_file', b['userfile'] / 'x.png', ERR)]
    return [
        ('user_file', b['userfile'], ERR),
        ('folder', b['user'], ERR),
        ('read_only', b.get('ro') and b['ro'] / 'x.json', ERR),
        ('full', b.get('full') and b['full'] / 'x.json', ERR),
        ('through_file', b['userfile'] / 'x.json', ERR),
        ('device', '/dev/null', ERR),
        ('fifo', b['fifo'], ERR),
        ('empty_name', '', ERR),
    ]


def in_files(b):
    """Hostile paths where a file is expected (all refused)."""
    return [('missing', b['root'] / 'nope.yaml'), ('folder', b['user']),
            ('device', '/dev/zero'), ('fifo', b['fifo']), ('huge', b['files']['huge'])] + [
        (name, b['files'][name]) for name in ('empty', 'binary', 'non_utf8', 'deep',
                                              'deep_block', 'bomb', 'recursive', 'bad_syntax',
                                              'tabs', 'top_list', 'top_scalar', 'top_string')]


def params_files(b):
    valid = {'null_params', 'valid', 'valid_1e6', 'empty', 'flat_any'}
    names = ['params_list', 'params_string', 'params_int', 'section_list', 'section_extra',
             'unknown_section', 'unknown_param', 'wrong_section', 'value_list', 'value_map',
             'value_string', 'value_huge_int', 'value_octal_like', 'key_int'] + sorted(valid)
    return [(n, b['files'][n], OK if n in valid else ERR) for n in names] + [
        (label, path, ERR) for label, path in in_files(b) if label != 'empty']


# --set NAME=VALUE: every notation (YAML 1.2 numbers, see core/yamlio.py)
NOTATIONS = [
    ('max_travel', '1e1', OK), ('max_travel', '1E1', OK), ('max_travel', '+2.5e+0', OK),
    ('max_travel', '.5e1', OK), ('max_travel', '4.', OK), ('max_travel', '0x4', OK),
    ('max_travel', '0o4', OK), ('max_travel', '004', OK), ('max_travel', '4 # battery', OK),
    ('alpha', '1e6', OK), ('alpha', '1e-9', OK), ('alpha', '1e-400', OK),
    ('robots', '1e0', OK), ('robots', '1.0', OK),
    ('max_travel', '1e400', ERR), ('max_travel', '-1e400', ERR), ('max_travel', 'inf', ERR),
    ('max_travel', '.inf', ERR), ('max_travel', 'nan', ERR), ('max_travel', '.NaN', ERR),
    ('max_travel', '0', ERR), ('max_travel', '-3', ERR), ('max_travel', '1_0', ERR),
    ('max_travel', '1:30', ERR), ('max_travel', '', ERR), ('max_travel', 'ten', ERR),
    ('max_travel', '\uff14', ERR), ('max_travel', '[4]', ERR), ('max_travel', '{a: 4}', ERR),
    ('max_travel', 'true', ERR), ('max_travel', '0b11', ERR), ('max_travel', '4e', ERR),
    ('robots', '1.5', ERR), ('robots', '1e3', ERR), ('robots', 'yes', ERR),
    ('robots', '-0', ERR), ('robots', str(2**70), ERR), ('seed', '-1', ERR),
    ('occlusion', 'yes', ERR), ('occlusion', 'on', ERR), ('strategy', 'best', ERR),
    ('nosuchparameter', '1', ERR), ('alpha', '1\n2', ERR),
]
NO_EQUALS = [('no_equals', 'alpha'), ('empty', ''), ('only_equals', '=')]

# refused by every number option: not a number, not finite, negative, not one number
NUMBERS = ['abc', 'nan', 'inf', '-inf', '1e400', '-1', '0x', '', ' ', '1,5', '[1]',
           '\u0661']  # the last: an Arabic-Indic digit, which Python's float() would accept


def number_options(command):
    """{flag: [(value, expected)]} of a command's number options, beyond NUMBERS."""
    err = {'count': [('0', ERR), ('2.5', ERR), ('1e12', ERR)],
           'positive': [('0', ERR), ('-0.0', ERR)],
           'domain': [('233', ERR), ('999', ERR), ('2.5', ERR)]}
    return {
        'run': {'--robots': err['count'] + [('1e0', OK)],
                '--seed': [('2.5', ERR), ('1e12', ERR), ('0', OK), ('1e1', OK)]},
        'launch': {'--robots': err['count'], '--seed': [('2.5', ERR), ('1e12', ERR)],
                   '--rate': err['positive'], '--duration': err['positive'],
                   '--domain-id': err['domain'], '--startup-timeout': err['positive'],
                   '--robots-per-process': [('0', ERR), ('2.5', ERR)]},
        'scene build': {'--metres-per-unit': err['positive'] + [('2', OK)],
                        '--voxel-size': err['positive'] + [('1e0', OK)]},
        'scene synth': {'--seed': [('2.5', ERR), ('1e12', ERR)],
                        '--voxel-size': err['positive']},
        'bench': {'--repeat': err['count']},
        'rviz': {'--robots': err['count'] + [('3', OK), ('1e0', OK)]},
        'experiment': {'--workers': err['count'], '--runs': [('0', ERR), ('2.5', ERR)],
                       '--domain-id': err['domain']},
    }.get(command, {})


def commands(b):
    """{command: base argv (without the slot under test), and its slots}.

    Each value: (argv builder taking {slot: value}, slots, cheap). ``cheap``: valid values are
    tried (the command then runs); otherwise only values that must be refused.
    """
    def run(v):
        return ['run', '--scene', v.get('scene', PIAZZA), *CHEAP_RUN, *v.get('extra', ()),
                '--out', v.get('out', b['root'] / f'run_{v["case"]}')]

    def build(v):  # no outlier removal: no open3d, a build of a few hundredths of a second
        return ['scene', 'build', v.get('input', b['bal']), '--set', 'outlier_neighbors=0',
                *v.get('extra', ()),
                '--out', v.get('out', b['root'] / f'build_{v["case"]}')]

    def synth(v):
        return ['scene', 'synth', *v.get('extra', ()),
                '--out', v.get('out', b['root'] / f'synth_{v["case"]}')]

    def fetch(v):
        return ['scene', 'fetch', 'trafalgar', '--base-url', 'http://127.0.0.1:9',
                '--cache', b['root'] / f'cache_{v["case"]}', *v.get('extra', ()),
                '--out', v.get('out', b['root'] / f'fetch_{v["case"]}')]

    def launch(v):
        return ['launch', '--scene', v.get('scene', PIAZZA), '--robots', '1',
                '--domain-id', '60', *v.get('extra', ()),
                '--out', v.get('out', b['root'] / f'launch_{v["case"]}')]

    def record(v):
        return ['launch', '--scene', PIAZZA, '--robots', '1', '--domain-id', '60',
                *v.get('extra', ()),
                '--record', v.get('out', b['root'] / f'record_{v["case"]}')]

    def print_run(v):  # writes the run folder's params file, starts nothing
        return ['launch', '--scene', v.get('scene', PIAZZA), '--robots', '1',
                '--domain-id', '60', '--print-ros2-run', *v.get('extra', ()),
                '--out', v.get('out', b['root'] / f'print_{v["case"]}')]

    def rviz(v):
        return ['rviz', *v.get('extra', ()), '--out',
                v.get('out_file', b['root'] / f'rviz_{v["case"]}.rviz')]

    def bench(v):
        args = ['bench', '--quick', '--scene', v.get('scene', PIAZZA), *v.get('extra', ())]
        if 'out_file' in v:
            args += ['--json', v['out_file']]
        return args

    def plot_series(v):
        return ['bench', '--quick', '--scene', PIAZZA, '--plot', v['out_file']]

    def experiment(v):
        return ['experiment', v.get('input', b['files']['exp_missing_scene']),
                *v.get('extra', ()), '--out', v.get('out', b['root'] / f'exp_{v["case"]}')]

    def view(v):
        return ['view', v.get('input', b['run']), '--out',
                v.get('out_file', b['root'] / f'view_{v["case"]}.html')]

    def plot(v):
        return ['plot', v.get('input', b['results']), '--report',
                v.get('out_file', b['root'] / f'report_{v["case"]}.md')]

    return {  # command: (argv maker, slots, output kind, cheap)
        'run': (run, ('out', 'params', 'set', 'numbers', 'scene'), 'run', True),
        'scene build': (build, ('out', 'params', 'set', 'numbers', 'input'), 'scene', True),
        'scene synth': (synth, ('out', 'params', 'set', 'numbers'), 'scene', False),
        'scene fetch': (fetch, ('out', 'params', 'set'), 'scene', False),
        'launch --out': (launch, ('out', 'params', 'set', 'numbers', 'scene'), 'launch',
                         False),
        'launch --record': (record, ('out',), 'launch', False),
        # the options are launch's (checked above): the slots where printing differs
        'launch --print-ros2-run': (print_run, ('out', 'params', 'scene'), 'launch', True),
        'rviz': (rviz, ('out_file', 'numbers'), 'rviz', True),
        'bench --json': (bench, ('out_file', 'params', 'set', 'numbers', 'scene'), 'bench',
                         False),
        'bench --plot': (plot_series, ('out_file',), 'bench-plot', False),
        'experiment': (experiment, ('out', 'numbers', 'input'), 'results', False),
        'plot': (plot, ('out_file', 'input'), 'report', False),
        'view': (view, ('out_file', 'input'), 'view', False),
    }


def cases(b):
    """Yield (id, argv, expected, outputs it may create) for every command x slot x value."""
    for command, (make, slots, kind, cheap) in commands(b).items():
        key = command.split(' --')[0]

        def case(slot, label, values, expected, made=(), make=make, command=command):
            cid = f'{command}|{slot}|{label}'
            argv = make({'case': zlib.crc32(cid.encode()), **values})
            return cid, argv, expected, made

        if 'out' in slots:
            for label, path, expected in out_folders(b, command.replace(' ', '_'), kind):
                if path is None or (expected == OK and not cheap):
                    continue
                yield case('out', label, {'out': path}, expected, [path])
        if 'out_file' in slots:
            for label, path, expected in out_files(b, kind):
                if path is not None:
                    yield case('out_file', label, {'out_file': path}, expected)
        if 'params' in slots:
            for label, path, expected in params_files(b):
                if expected == OK and not cheap:
                    continue
                yield case('params', label, {'extra': ('--params', path)}, expected, ['*'])
        if 'set' in slots:
            for name, value, expected in NOTATIONS:
                if expected == OK and not cheap or key == 'scene build' and expected == OK \
                        and name not in ('max_travel',):
                    continue
                yield case('set', f'{name}={value!r}', {'extra': ('--set', f'{name}={value}')},
                           expected, ['*'])
            for label, text in NO_EQUALS:
                yield case('set', label, {'extra': ('--set', text)}, ERR)
        if 'numbers' in slots:
            for flag, values in number_options(key).items():
                for value, expected in [(v, ERR) for v in NUMBERS] + values:
                    if expected == OK and not cheap:
                        continue
                    yield case('numbers', f'{flag}={value!r}', {'extra': (flag, value)},
                               expected, ['*'])
        if 'scene' in slots:
            for label, folder in [*b['bad_bundles'].items(), ('missing', b['root'] / 'nope'),
                                  ('file', b['userfile']), ('user_folder', b['user']),
                                  ('device', '/dev/null')]:
                yield case('scene', label, {'scene': folder}, ERR)
            if key == 'bench':
                for spec in ('synthetic:1e12', 'synthetic:inf', 'synthetic:nan', 'synthetic:-5',
                             'synthetic:1e3,1e12', 'synthetic:', 'synthetic:a,b,c'):
                    yield case('scene', spec, {'scene': spec}, ERR)
        if 'input' in slots:
            inputs = [(label, path, ERR) for label, path in in_files(b)]
            if key == 'scene build':
                inputs += [('multi_stream_bz2', b['bal_multi'], OK),
                           ('trailing_garbage_bz2', b['bal_trailing'], ERR),
                           ('ply_1e12', b['ply_huge'], ERR)]
            if key == 'experiment':
                inputs += [(n, b['files'][n], ERR) for n in b['files'] if n.startswith('exp_')]
            if key == 'plot':
                inputs = [('missing', b['root'] / 'nope', ERR), ('file', b['userfile'], ERR),
                          ('user_folder', b['user'], ERR), ('empty_results', b['results'], ERR)]
            if key == 'view':
                inputs = [('missing', b['root'] / 'nope', ERR), ('file', b['userfile'], ERR),
                          ('user_folder', b['user'], ERR), ('bundle', b['bundle'], ERR),
                          ('results', b['results'], ERR), ('device', '/dev/null', ERR),
                          ('fifo', b['fifo'], ERR)]
            for label, path, expected in inputs:
                yield case('input', label, {'input': path}, expected, ['*'])
    # commands whose only argument is a path to read
    for label, path in [*in_files(b), ('bundle', b['bundle']), *b['bad_bundles'].items()]:
        expected = OK if label == 'bundle' else ERR
        yield f'scene info|name|{label}', ['scene', 'info', path], expected, ()
    yield 'bag recover|bag|cut', ['bag', 'recover', b['bag_cut']], OK, [b['bag_cut']]
    if b.get('robag'):
        yield 'bag recover|bag|read_only', ['bag', 'recover', b['robag']], ERR, ()
    for label, path, expected in [('bag', b['bag'], OK), ('mcap_file', b['bag'] / 'bag.mcap', OK),
                                  ('garbage', b['garbage_bag'], ERR),
                                  ('missing', b['root'] / 'nope', ERR),
                                  ('user_folder', b['user'], ERR),
                                  ('user_file', b['userfile'], ERR), ('device', '/dev/null', ERR)]:
        yield f'bag info|bag|{label}', ['bag', 'info', path], expected, ()
        if label not in ('bag', 'mcap_file'):
            yield f'bag recover|bag|{label}', ['bag', 'recover', path], expected, ()
    for argv, expected in [([], ERR), (['bogus'], ERR), (['params'], OK),
                           (['params', '--format', 'toml'], ERR), (['run'], ERR),
                           (['scene', 'build'], ERR), (['--nope'], ERR)]:
        yield f'usage|{" ".join(argv) or "none"}', argv, expected, ()


def _entries(root):
    """Return {relative path: (is folder, size, mtime)} of everything under ``root``."""
    out = {}
    root = str(root)
    start = len(root) + 1
    for folder, dirs, files in os.walk(root):
        for name in dirs:
            out[os.path.join(folder, name)[start:]] = (True, 0, 0)
        for name in files:
            path = os.path.join(folder, name)
            try:
                st = os.lstat(path)
            except OSError:
                continue
            out[path[start:]] = (False, st.st_size, st.st_mtime_ns)
    return out


def _expected():
    """Return {case id: expected}, computed from a sandbox layout that does not need the
    mounts."""
    fake = {'root': Path('/sandbox'), 'work': Path('/sandbox/work'), 'user': Path('/s/u'),
            'userfile': Path('/s/f'), 'ro': Path('/s/ro'), 'full': Path('/s/full'),
            'busy': Path('/s/busy'), 'bal': Path('/s/b.txt'), 'bal_multi': Path('/s/m'),
            'bal_trailing': Path('/s/t'), 'ply_huge': Path('/s/p'), 'bundle': Path('/s/bu'),
            'bad_bundles': {n: Path(n) for n in (
                'zero_points', 'dims_z', 'origin', 'dims_fraction', 'dims_huge', 'dims_bool',
                'size_nan', 'size_negative', 'count', 'cameras_count', 'map_resolution',
                'map_origin', 'map_image_device', 'point_far')},
            'files': {n: Path(n) for n in FILE_NAMES}, 'fifo': Path('/s/fifo'),
            'results': Path('/s/r'), 'bag': Path('/s/bag'), 'bag_cut': Path('/s/bc'),
            'garbage_bag': Path('/s/g'), 'robag': Path('/s/rb'),
            'runfolder': Path('/s/rf'), 'user_png': Path('/s/u.png'),
            'user_svg': Path('/s/d.png'), 'folder_png': Path('/s/p.png'),
            'run': Path('/s/run')}
    return {c[0]: c[2] for c in cases(fake)}


FILE_NAMES = (
    'empty', 'binary', 'non_utf8', 'deep', 'deep_block', 'bomb', 'recursive', 'bad_syntax',
    'tabs', 'top_list', 'top_scalar', 'top_string', 'params_list', 'params_string',
    'params_int', 'section_list', 'section_extra', 'unknown_section', 'unknown_param',
    'wrong_section', 'flat_any', 'value_list', 'value_map', 'value_string', 'value_huge_int',
    'value_octal_like', 'key_int', 'null_params', 'valid_1e6', 'valid', 'exp_seeds_huge',
    'exp_seeds_float', 'exp_robots_huge', 'exp_product', 'exp_scenes_string', 'exp_scenes_map',
    'exp_strategies_int', 'exp_ros_rate', 'exp_missing_scene', 'exp_params_list', 'huge')
EXPECTED = _expected()
CASE_IDS = list(EXPECTED)
corpus_report.register('hostile-argument corpus', 'test_hostile_arguments_give_exit_0_or_one_line',
                       EXPECTED)


@pytest.fixture
def guards(monkeypatch):
    """Fail loudly (instead of starting a graph, a benchmark or a sweep) if a refused value
    got through."""
    from viscover_ros.bench import report
    from viscover_ros.experiments import runner
    from viscover_ros.launch import launcher

    def stop(what):
        def fail(*args, **kwargs):
            raise AssertionError(f'{what} started: the arguments were not refused')
        return fail

    monkeypatch.setattr(launcher.Launcher, 'start', stop('the ROS graph'))
    monkeypatch.setattr(report, 'load_baseline', stop('the benchmark'))
    monkeypatch.setattr(runner, '_pool_results', stop('the sweep'))


@pytest.fixture(scope='module')
def corpus(box):
    """Return {case id: (id, argv, expected, outputs)} for this sandbox."""
    return {c[0]: c for c in cases(box)}


@pytest.mark.parametrize('case_id', CASE_IDS)
def test_hostile_arguments_give_exit_0_or_one_line(box, corpus, guards, monkeypatch, case_id):
    found = corpus
    if case_id not in found:
        pytest.skip('this sandbox has no such destination (tmpfs mounts need root)')
    _, argv, expected, made = found[case_id]
    monkeypatch.chdir(box['work'])
    before = _entries(box['root'])
    rc, stdout, stderr = run_cli(argv)
    after = _entries(box['root'])
    assert 'Traceback' not in stdout + stderr
    if expected == OK:
        assert rc == 0, stderr
    else:
        assert rc == 2, (rc, stdout[-500:], stderr)
        lines = stderr.splitlines()
        assert len(lines) == 1 and 'error' in lines[0], stderr
    changed = {k for k in set(before) | set(after) if before.get(k) != after.get(k)}
    assert not any(atomic.TEMP_RE.match(Path(k).name) for k in after), 'a temporary is left'
    if rc != 0 or not made:
        assert not changed, f'{case_id} changed {sorted(changed)[:5]}'
    else:
        own = [str(Path(os.path.abspath(m)).relative_to(box['root'])) for m in made
               if m != '*']
        unexpected = {k for k in changed if not any(k == o or k.startswith(o + '/') or
                                                    o.startswith(k + '/') for o in own)}
        if '*' not in made:
            assert not unexpected, f'{case_id} changed {sorted(unexpected)[:5]}'
        else:  # the command's own default output (run_..., build_...) appeared, nothing else
            assert all(before.get(k) is None for k in changed), sorted(changed)[:5]
    for name in ('keep.txt',):
        assert (box['work'] / name).read_text() == 'mine\n'
    with contextlib.suppress(FileNotFoundError):
        assert (box['user'] / 'thesis.txt').read_text() == 'three years\n'
