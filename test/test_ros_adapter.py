"""observation_adapter as a real process: a features cloud whose points are all NaN is no view
(issue D item 8): refused with the reason and counted, no Observation published; the next good
cloud is one."""

import numpy as np
import pytest

from ros_helpers import domain_id, Processes, requires_ros, ros_context, spin_until

pytestmark = [pytest.mark.ros, requires_ros]


@pytest.fixture
def adapter(tmp_path):
    """Robot 1's observation_adapter alone (signing off: no controller here); yields domain."""
    domain = domain_id()
    procs = Processes(domain, tmp_path)
    proc = procs.start('viscover_ros.ros.nodes.observation_adapter', '-r', '__ns:=/robot_1',
                       '-p', 'robot_id:=1', '-p', 'signing:=false', '-p', 'observe_timeout:=5.0')
    yield domain
    status = procs.stop(proc)
    procs.close()
    assert status == 0, proc.log_path.read_text()[-2000:]


def test_an_all_nan_cloud_is_dropped_with_its_reason_and_counted(adapter):
    from sensor_msgs.msg import PointCloud2
    from tf2_msgs.msg import TFMessage

    from viscover_interfaces.msg import Observation
    from viscover_interfaces.srv import Observe
    from viscover_ros.core import transforms as T
    from viscover_ros.ros import convert
    from viscover_ros.ros.qos import OBSERVATIONS, RELIABLE, TF_STATIC

    with ros_context(adapter) as (_, node, ex):
        seen = []
        node.create_subscription(Observation, '/robot_1/observations', seen.append, OBSERVATIONS)
        tf = node.create_publisher(TFMessage, '/tf_static', TF_STATIC)
        stamp = node.get_clock().now().to_msg()
        tf.publish(TFMessage(transforms=[
            convert.transform_msg(T.planar(1.0, 2.0, 0.0), 'map', 'robot_1/base_link', stamp),
            convert.transform_msg(T.camera_mount(1.5) @ T.optical_in_camera(),
                                  'robot_1/base_link', 'robot_1/camera_optical_frame', stamp)]))
        pub = node.create_publisher(PointCloud2, '/robot_1/features', RELIABLE)
        client = node.create_client(Observe, '/robot_1/observe')
        assert spin_until(ex, lambda: pub.get_subscription_count() > 0
                          and client.service_is_ready(), 30.0)

        def observe(xyz):
            future = client.call_async(Observe.Request())
            # the adapter takes the first cloud after the request: send until it answers
            while not future.done():
                pub.publish(convert.xyz_cloud(np.asarray(xyz, dtype=np.float64),
                                              'robot_1/camera_optical_frame',
                                              node.get_clock().now().to_msg()))
                spin_until(ex, future.done, 0.2)
            return future.result()

        nan = np.full((5, 3), np.nan)
        first, second = observe(nan), observe(nan)
        good = observe([[0.0, 0.0, 4.0], [np.nan, 0.0, 1.0]])
        assert spin_until(ex, lambda: seen, 10.0)
    for resp, count in ((first, 1), (second, 2)):
        assert not resp.success
        assert resp.message.startswith('features cloud dropped (non_finite): all 5 points')
        assert f'{count} such clouds so far' in resp.message
    assert good.success and good.step == 0 and good.points == 1, good.message
    assert [o.step for o in seen] == [0], 'no Observation for the dropped clouds'
    xyz, _ = convert.observation_points(seen[0].points)
    assert xyz[0] == pytest.approx([5.0, 2.0, 1.5], abs=1e-5)  # 4 m ahead of the camera
