"""The message definitions a viscover bag holds, for rosbags (no rclpy).

ROS 2 Kilted's types plus viscover_interfaces' messages, read from the .msg files in the source
tree or, installed, from the interfaces' share folder. The recorder writes bags with it; the bag
tools, the viewer and the Foxglove bridge read them with it.
"""

from pathlib import Path

from rosbags.typesys import get_types_from_msg, get_typestore, Stores

INTERFACES = Path(__file__).resolve().parents[2] / 'viscover_interfaces'


def viscover_types():
    """Return {type name: definition} of viscover_interfaces' messages, for rosbags."""
    types = {}
    folder = INTERFACES / 'msg'
    if not folder.is_dir():  # installed: the .msg files are in the interfaces' share folder
        from ament_index_python.packages import get_package_share_directory
        folder = Path(get_package_share_directory('viscover_interfaces')) / 'msg'
    for path in sorted(folder.glob('*.msg')):
        types.update(get_types_from_msg(path.read_text(),
                                        f'viscover_interfaces/msg/{path.stem}'))
    return types


def typestore():
    """Return a rosbags typestore of ROS 2 Kilted plus viscover_interfaces."""
    store = get_typestore(Stores.ROS2_KILTED)
    store.register(viscover_types())
    return store


def service_schemas(store, srv):
    """Return (request, response) ros2msg schema texts of viscover_interfaces' service ``srv``
    ('NextGoal'), as the Foxglove WebSocket protocol advertises a service; its two halves are
    registered in ``store`` as messages (rosbags knows no services)."""
    folder = INTERFACES / 'srv'
    if not folder.is_dir():
        from ament_index_python.packages import get_package_share_directory
        folder = Path(get_package_share_directory('viscover_interfaces')) / 'srv'
    halves = (folder / f'{srv}.srv').read_text().split('\n---\n')
    texts = []
    for half, part in zip(halves, ('Request', 'Response')):
        name = f'viscover_interfaces/msg/{srv}_{part}'
        # relative names are the package's messages (rosbags would look under srv/msg/)
        store.register(get_types_from_msg(half.replace('\nSignature ', '\nviscover_interfaces/'
                                                       'Signature '), name))
        texts.append(store.generate_msgdef(name, ros_version=2)[0])
    return tuple(texts)
