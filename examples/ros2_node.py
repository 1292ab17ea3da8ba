"""evade3d's controller as a ROS 2 node (see docs/ros2.md).

UNTESTED HERE: ROS 2 (rclpy and the message packages) is not on PyPI, so this node has
never run in this project's CI. Only its frame helpers (``cloud_to_ned``,
``enu_to_ned``, ``ned_to_enu``) are tested, by tests/test_docs.py, without ROS.

Subscribes to ``odom`` (nav_msgs/Odometry: pose of base_link in the odom frame) and
``sonar/points`` (sensor_msgs/PointCloud2 in base_link, or already in odom); on each
cloud it calls ``Evader.step`` once and publishes ``cmd_vel_world``
(geometry_msgs/TwistStamped: the velocity command in the odom frame, m/s).

Frames: ROS uses ENU for odom (x east, y north, z up; REP 103) and FLU for base_link
(x forward, y left, z up); evade3d uses NED (x north, y east, z down, z is depth).
Run: ``python3 examples/ros2_node.py --ros-args -p goal:="[500.0, 0.0, -50.0]"``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation

ENU_TO_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # its own inverse


def enu_to_ned(v: ArrayLike) -> np.ndarray:
    """(..., 3) ENU vectors (x east, y north, z up) as NED (x north, y east, z down)."""
    return np.asarray(v, dtype=float) @ ENU_TO_NED.T


ned_to_enu = enu_to_ned  # the same swap


def cloud_to_ned(
    points_flu: ArrayLike, position_enu: ArrayLike, quat_xyzw: ArrayLike
) -> np.ndarray:
    """Points (n, 3) in base_link (FLU) as evade3d's inertial NED points.

    position_enu, quat_xyzw: the odometry pose of base_link in odom (ENU), as in
    nav_msgs/Odometry.pose.pose. A cloud already in odom: pass zeros and (0, 0, 0, 1).
    """
    pts = np.asarray(points_flu, dtype=float).reshape(-1, 3)
    world_enu = Rotation.from_quat(quat_xyzw).apply(pts) + np.asarray(position_enu, float)
    return enu_to_ned(world_enu)


def main() -> None:  # pragma: no cover - needs ROS 2
    import rclpy
    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry
    from rclpy.node import Node
    from sensor_msgs.msg import PointCloud2
    from sensor_msgs_py import point_cloud2

    from evade3d import ControllerConfig, Evader, InputError, VehicleConfig

    class EvaderNode(Node):
        def __init__(self) -> None:
            super().__init__("evade3d")
            goal = self.declare_parameter("goal", [500.0, 0.0, -50.0]).value  # odom, ENU
            dt = self.declare_parameter("dt", 1.0).value  # s, the sonar's ping period
            max_speed = self.declare_parameter("max_speed", 2.0).value  # m/s
            safety = self.declare_parameter("safety_radius", 5.0).value  # m
            self.goal_ned = enu_to_ned(goal)
            vehicle = VehicleConfig(
                min_speed=min(0.2, max_speed), max_speed=max_speed, max_accel=0.5,
                max_turn_rate=0.5, safety_radius=safety, collision_radius=safety / 2,
            )  # fmt: skip
            self.evader = Evader(vehicle, ControllerConfig(), dt=dt)
            self.odom: Odometry | None = None
            self.create_subscription(Odometry, "odom", self.on_odom, 10)
            self.create_subscription(PointCloud2, "sonar/points", self.on_cloud, 10)
            self.publisher = self.create_publisher(TwistStamped, "cmd_vel_world", 10)

        def on_odom(self, msg: Odometry) -> None:
            self.odom = msg

        def on_cloud(self, msg: PointCloud2) -> None:
            if self.odom is None:
                self.get_logger().warn("no odometry yet: cloud skipped")
                return
            pose, twist = self.odom.pose.pose, self.odom.twist.twist
            p = [pose.position.x, pose.position.y, pose.position.z]
            quat = [pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w]
            xyz = point_cloud2.read_points_numpy(msg, field_names=("x", "y", "z"), skip_nans=True)
            in_odom = msg.header.frame_id == self.odom.header.frame_id
            points = cloud_to_ned(
                xyz, [0, 0, 0] if in_odom else p, [0, 0, 0, 1] if in_odom else quat
            )
            v_body = [twist.linear.x, twist.linear.y, twist.linear.z]  # child frame (REP 105)
            velocity = enu_to_ned(Rotation.from_quat(quat).apply(v_body))
            t = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
            try:
                cmd, record = self.evader.step(t, enu_to_ned(p), velocity, points, self.goal_ned)
            except InputError as exc:  # e.g. a repeated time stamp
                self.get_logger().warn(f"evade3d: {exc}")
                return
            out = TwistStamped()
            out.header.stamp = msg.header.stamp
            out.header.frame_id = self.odom.header.frame_id
            out.twist.linear.x, out.twist.linear.y, out.twist.linear.z = map(float, ned_to_enu(cmd))
            self.publisher.publish(out)
            if not record.safe:
                self.get_logger().warn(f"no safe command ({record.branch})")

    rclpy.init()
    node = EvaderNode()
    try:
        rclpy.spin(node)
    finally:
        node.destroy_node()
        rclpy.shutdown()


if __name__ == "__main__":
    main()
