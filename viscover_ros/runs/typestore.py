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
