"""Shared fixtures: parameters, the committed piazza, the scenes built from the real BAL data.

The BAL problems are read in place from ../shared/data (never copied into the repository);
tests that need them skip with a reason when they are absent.
"""

from hypothesis import settings
import numpy as np
import pytest

from helpers import DUBROVNIK, REPO, TRAFALGAR
from viscover_ros.core import params as P

# property tests draw the same examples on every run (a red CI run must be reproducible, and a
# green one must not turn red by chance); set HYPOTHESIS_PROFILE=explore to search afresh
settings.register_profile('viscover', derandomize=True, deadline=None, print_blob=True)
settings.register_profile('explore', deadline=None, print_blob=True)
settings.load_profile(__import__('os').environ.get('HYPOTHESIS_PROFILE', 'viscover'))


@pytest.fixture(scope='session', autouse=True)
def ros_log_dir(tmp_path_factory):
    """rcl's log files of the ROS processes the tests start go to the session's temporary
    folder, not into ~/.ros/log (one file per process, thousands per suite)."""
    import os

    if 'ROS_LOG_DIR' in os.environ:
        yield os.environ['ROS_LOG_DIR']
        return
    os.environ['ROS_LOG_DIR'] = str(tmp_path_factory.mktemp('ros_log'))
    try:
        yield os.environ['ROS_LOG_DIR']
    finally:
        del os.environ['ROS_LOG_DIR']


@pytest.fixture
def rng(request):
    """Return a Generator seeded from the test's name (stable across runs and orderings)."""
    seed = sum(map(ord, request.node.nodeid)) % (2**31)
    return np.random.default_rng(seed)


@pytest.fixture(scope='session')
def defaults():
    """Return the schema's default parameters (a fresh copy per use is the caller's job)."""
    return P.resolve()


@pytest.fixture(scope='session')
def piazza():
    """Return the committed maps/piazza Scene."""
    from viscover_ros.scene.model import Scene

    return Scene.load(REPO / 'maps' / 'piazza')


def _bal(path):
    if not path.is_file():
        pytest.skip(f'{path} is not available')
    from viscover_ros.scene.bal import read_bal

    return read_bal(path)


@pytest.fixture(scope='session')
def trafalgar_recon():
    """Return the Trafalgar Reconstruction (21 cameras, 11315 points)."""
    return _bal(TRAFALGAR)


@pytest.fixture(scope='session')
def dubrovnik_recon():
    """Return the Dubrovnik Reconstruction (16 cameras, 22106 points)."""
    return _bal(DUBROVNIK)


@pytest.fixture(scope='session')
def trafalgar(trafalgar_recon):
    """Return the Trafalgar Scene built with the default parameters."""
    from viscover_ros.scene.model import build_scene

    return build_scene(trafalgar_recon, P.resolve())


@pytest.fixture(scope='session')
def dubrovnik(dubrovnik_recon):
    """Return the Dubrovnik Scene built with the default parameters."""
    from viscover_ros.scene.model import build_scene

    return build_scene(dubrovnik_recon, P.resolve())
