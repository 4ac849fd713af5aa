"""The parameters a scene bundle fixed when it was built, and a run's parameters made to match.

A bundle is voxelised, cropped and given its occupancy grid once, by ``viscover scene build``
(or synth, fetch, an experiment's re-voxelising): the ``scene_build`` parameters of
core/params.py (voxel_size, grid_offset, obstacle_min_z, ...) are then facts of the bundle, not
settings of a run. A run that was handed another value would run on the bundle's grid while
recording the value it was handed. So, for a run on an existing bundle:

- a value given on the command line (``--set voxel_size=0.5``, ``--voxel-size``) that is not
  the bundle's is refused (a ConfigError of one line naming the parameter, both values and the
  bundle); an equal value passes;
- every other value of these parameters (a default, a parameters file's) is replaced by the
  bundle's, so that metrics.json and params.yaml record what the run used.

What the bundle was built with is its scene.yaml's ``build`` record; the voxel size is its
grid's, and a grid_offset that an older bundle does not record is read from its grid's origin
(a lattice point sits at ``(k + grid_offset) * voxel_size``). A parameter the bundle does not
record keeps the run's value, and giving it on the command line is refused (it cannot be
checked).
"""

import math

from viscover_ros.core import params as P
from viscover_ros.util.errors import ConfigError

BUILD_PARAMS = tuple(p.name for p in P.PARAMS if p.section == P.SCENE_BUILD)
OFFSET_DIGITS = 9  # grid_offset read from an origin is rounded to this many decimals [voxels]


def built_with(scene):
    """Return {parameter: value} of the scene_build parameters ``scene`` records (Scene)."""
    record = scene.meta.get('build')
    record = record if isinstance(record, dict) else {}
    out = {}
    for name in BUILD_PARAMS:
        if name in record:
            try:
                out[name] = P.BY_NAME[name].check(record[name])
            except ConfigError:
                continue  # a record the schema refuses says nothing usable
    out['voxel_size'] = float(scene.grid.size)  # the grid is what every run uses
    if 'grid_offset' not in out:
        frac = float(scene.grid.origin[0]) / scene.grid.size
        offset = round(frac - math.floor(frac), OFFSET_DIGITS) % 1.0
        out['grid_offset'] = offset
    return out


def _same(a, b):
    if isinstance(a, float) or isinstance(b, float):
        return math.isclose(float(a), float(b), rel_tol=1e-9, abs_tol=1e-12)
    return a == b


def as_built(scene, params, given, where):
    """Return ``params`` with the scene_build parameters the bundle records set to its values.

    scene: the Scene of the bundle; params: {name: value}, every effective parameter; given:
    the names set on the command line (a differing value of one of them is a ConfigError);
    where: the bundle, as the error names it.
    """
    fixed = built_with(scene)
    out = dict(params)
    for name in BUILD_PARAMS:
        if name in fixed:
            if name in given and not _same(params[name], fixed[name]):
                unit = P.BY_NAME[name].unit
                unit = f' {unit}' if unit else ''
                raise ConfigError(
                    f'parameter {name}: {params[name]!r}{unit} given, but the scene bundle '
                    f'{where} was built with {fixed[name]!r}{unit}; build a bundle with it '
                    f'(viscover scene build) or leave {name} out')
            out[name] = fixed[name]
        elif name in given:
            raise ConfigError(f'parameter {name}: the scene bundle {where} does not record the '
                              f'{name} it was built with, so a value cannot be checked; build a '
                              f'bundle with it (viscover scene build) or leave {name} out')
    return out
