"""A stand-in camera driver for the transport tests: a plain rclpy publisher in a process of its own.

    python cloud_publisher.py FRAME.pcd RATE_HZ COUNT {default,sensor_data} FRAME_ID

``default``: ``create_publisher(PointCloud2, topic, 10)`` (RELIABLE, KEEP_LAST 10,
what a driver written without QoS thought gives); ``sensor_data``: rclpy's
``qos_profile_sensor_data`` (BEST_EFFORT, KEEP_LAST 5).  It publishes COUNT
clouds at RATE_HZ on ``/camera/depth_registered/points``, each with a new stamp,
prints ``sent N`` at the end and exits 0.  No DDS profile is read unless the
environment names one.
"""

import sys
import time


def main(argv):
    pcd, rate, count, qos, frame_id = argv[1], float(argv[2]), int(argv[3]), argv[4], argv[5]
    import rclpy
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import PointCloud2
    from std_msgs.msg import Header

    import msg_adapters
    from clothgrasp_ros.io.pcd import read_pcd

    rclpy.init()
    node = rclpy.create_node("stand_in_driver")
    pub = node.create_publisher(
        PointCloud2,
        "/camera/depth_registered/points",
        qos_profile_sensor_data if qos == "sensor_data" else 10,
    )
    msg = msg_adapters.to_pointcloud2(read_pcd(pcd), Header(frame_id=frame_id))
    # wait for the three nodes' subscriptions (at most 30 s), as a driver started first
    # would be heard
    deadline = time.monotonic() + 30
    while pub.get_subscription_count() < 2 and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
    period = 1.0 / rate
    t_next = time.monotonic()
    for _ in range(count):
        msg.header.stamp = node.get_clock().now().to_msg()
        pub.publish(msg)
        t_next += period
        while time.monotonic() < t_next:
            rclpy.spin_once(node, timeout_sec=max(t_next - time.monotonic(), 0.0))
    time.sleep(1.0)  # let the last reliable samples be acknowledged
    print(f"sent {count}", flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
