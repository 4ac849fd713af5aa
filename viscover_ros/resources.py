"""Where viscover finds its own files: the package's share folder and scene bundles by name.

Below both the CLI and the nodes (each needs a scene given by name), above nothing but the
core's errors. In a source checkout the share is the repository root; in a colcon or pip
install it is ``share/viscover_ros`` (found through the ament index).
"""

from pathlib import Path

from viscover_ros.core.errors import ViscoverError

PACKAGE = 'viscover_ros'


def package_root():
    """Return the folder holding config/ and maps/ (the source tree or the installed share)."""
    here = Path(__file__).resolve().parent.parent
    if (here / 'config').is_dir():
        return here
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory(PACKAGE))
    except (ImportError, LookupError, ValueError):
        return here


def resolve_scene(name):
    """Return the bundle folder for a path or a name under maps/ (cwd first, then the package)."""
    p = Path(name)
    if p.is_dir():
        return p
    for base in (Path.cwd() / 'maps', package_root() / 'maps'):
        if (base / name).is_dir():
            return base / name
    hint = ''
    if Path(name).name == 'piazza':
        hint = ' (make it with: viscover scene synth --out maps/piazza --seed 0)'
    raise ViscoverError(f'{name}: no such scene bundle{hint}')
