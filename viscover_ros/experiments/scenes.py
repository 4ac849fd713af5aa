"""The scenes of a sweep: BAL reconstructions built once, in the parent, and cached as bundles.

Workers only ``Scene.load`` a bundle folder, so every run of a sweep sees the same points and
grids however (and wherever) it runs. A cached bundle is rebuilt when its BAL file, its build
parameters, its scale or the code that builds it change (its ``build_key`` in scene.yaml says
which it was built from).
"""

import hashlib
import json
from pathlib import Path

from viscover_ros.core import params as P
from viscover_ros.scene.model import build_scene, Scene
from viscover_ros.util import yamlio

SCENES_DIR = 'scenes'  # under the results folder


def file_digest(path, chunk=1 << 20):
    """Return the sha1 hex digest of a file's bytes."""
    h = hashlib.sha1()
    with open(path, 'rb') as f:
        for block in iter(lambda: f.read(chunk), b''):
            h.update(block)
    return h.hexdigest()


def bundle_fingerprint(folder):
    """Return a digest of what a run sees of a bundle: its points, its map and its grid."""
    folder = Path(folder)
    meta = yamlio.load(folder / 'scene.yaml', 'scene.yaml')
    grid = {k: meta[k] for k in ('voxel_size', 'origin', 'dims')}
    h = hashlib.sha1(json.dumps(grid, sort_keys=True).encode())
    for name in ('points.npy', 'map.pgm'):
        h.update(file_digest(folder / name).encode())
    return h.hexdigest()[:16]


def build_params(exp, spec):
    """Return the effective parameters a BAL scene is built with."""
    return P.resolve(overrides={**exp.scene_build, **spec.build})


def _build_key(exp, spec):
    from viscover_ros.experiments.plan import code_digest

    source = (file_digest(spec.path) if spec.kind == 'bal'
              else bundle_fingerprint(spec.path))
    doc = {spec.kind: source, 'metres_per_unit': spec.metres_per_unit,
           'code': code_digest(),
           'build': {k: v for k, v in sorted(build_params(exp, spec).items())
                     if P.BY_NAME[k].section in (P.SCENE_BUILD,) or k == 'camera_height'}}
    return hashlib.sha1(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:16]


def _built_key(folder):
    """Return the build_key a cached bundle's scene.yaml says it was built from (None
    without one)."""
    if not (folder / 'scene.yaml').is_file():
        return None
    return (yamlio.load(folder / 'scene.yaml', 'scene.yaml') or {}).get('build_key')


def prepare_scenes(exp, out, log=print):
    """Return {scene name: (bundle folder, fingerprint, Scene)} for every scene of ``exp``.

    BAL scenes are built (or reused from ``out/scenes/NAME``); bundle scenes are loaded where
    they are, or, with ``build`` overrides, re-voxelised from their points into
    ``out/scenes/NAME`` (no second crop or outlier removal: the points are the bundle's).
    Errors in a scene (a corrupt file, no free cell) raise ViscoverError.
    """
    from viscover_ros.scene.bal import read_bal
    from viscover_ros.scene.model import finish_scene

    out = Path(out)
    result = {}
    for spec in exp.scenes:
        if spec.kind == 'bundle' and spec.build:
            folder = out / SCENES_DIR / spec.name
            key = _build_key(exp, spec)
            if _built_key(folder) != key:
                log(f're-voxelising scene {spec.name} from {spec.path}')
                src = Scene.load(spec.path)
                q = dict(build_params(exp, spec), crop_percentile=100.0, outlier_neighbors=0)
                meta = {k: v for k, v in src.meta.items()
                        if k not in ('voxel_size', 'origin', 'dims', 'build')}
                scene = finish_scene(src.points, src.cameras, q, meta)
                scene.meta['build_key'] = key
                scene.save(folder)
        elif spec.kind == 'bundle':
            folder = spec.path
        else:
            folder = out / SCENES_DIR / spec.name
            key = _build_key(exp, spec)
            if _built_key(folder) != key:
                log(f'building scene {spec.name} from {spec.path}')
                scene = build_scene(read_bal(spec.path), build_params(exp, spec),
                                    spec.metres_per_unit)
                scene.meta['build_key'] = key
                scene.meta['scale_rule'] = ('given metres_per_unit' if spec.metres_per_unit
                                            else 'median camera at camera_height (SPEC.md)')
                scene.save(folder, force=True)  # OUT/scenes is ours (a results folder)
        scene = Scene.load(folder)
        result[spec.name] = (Path(folder), bundle_fingerprint(folder), scene)
    return result
