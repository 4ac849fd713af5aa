"""Where viscover finds its own files: the package's share folder and scene bundles by name.

Below both the CLI and the nodes (each needs a scene given by name), above nothing but the
core's errors. In a source checkout the share is the repository root; in a colcon or pip
install it is ``share/viscover_ros`` (found through the ament index).
"""

from pathlib import Path

from viscover_ros.util.errors import ViscoverError

PACKAGE = 'viscover_ros'


def package_root():
    """Return the folder holding config/ and maps/ (the source tree or the installed share)."""
    here = Path(__file__).resolve().parents[2]
    if (here / 'config').is_dir():
        return here
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory(PACKAGE))
    except (ImportError, LookupError, ValueError):
        return here


def resolve_scene(name):
    """Return the bundle folder of a scene given as a folder or by name.

    A folder that exists is used as it is. A name (``piazza``) is looked up in ``./maps/`` and
    then in the package's ``maps/`` (the installed share), and so is a relative path that does
    not exist from here (``maps/piazza``): the default params file then works from any folder.
    """
    p = Path(name)
    if p.is_dir():
        return p
    candidates = [Path.cwd() / 'maps' / p, package_root() / 'maps' / p]
    if not p.is_absolute():
        candidates.append(package_root() / p)
    for folder in candidates:
        if folder.is_dir():
            return folder
    hint = ''
    if Path(name).name == 'piazza':
        hint = ' (make it with: viscover scene synth --out maps/piazza --seed 0)'
    raise ViscoverError(f'{name}: no such scene bundle{hint}')
