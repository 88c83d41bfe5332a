"""Deliberately broken copies of the example controller (examples/se3_controller), for the contract's tests:

    python3 test/broken_node.py late|nan|wrong_type|silent|exit|unclean [--ros-args ...]

late: every answer 60 ms after its tick (a parameter file sets the deadline below that); nan: every wrench rate
NaN; wrong_type: /nuc/jerk_command published as std_msgs/String; silent: never announces itself; exit: exits
with 3 at once; unclean: flies as the example does, and exits with 3 when it is stopped.
"""

import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples" / "se3_controller"))

import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from rclpy.executors import ExternalShutdownException  # noqa: E402
from std_msgs.msg import String  # noqa: E402

from se3_controller import node as se3  # noqa: E402


def main() -> int:
    mode = sys.argv[1]
    if mode == "exit":
        print("broken: exiting with 3", flush=True)
        return 3
    send = se3.SE3Node._send
    if mode == "late":
        def late(self, *a):
            time.sleep(0.06)
            send(self, *a)
        se3.SE3Node._send = late
    elif mode == "nan":
        def nan(self, header, jerk, zeta, f_rate, tau_rate, *rest):
            send(self, header, jerk, zeta, np.full(3, math.nan), tau_rate, *rest)
        se3.SE3Node._send = nan
    elif mode == "silent":
        se3.SE3Node._check_ready = lambda self: None
    rclpy.init(args=sys.argv)
    n = se3.SE3Node()
    if mode == "wrong_type":
        n.destroy_publisher(n.pub_jerk)
        n.pub_jerk = n.create_publisher(String, "/nuc/jerk_command", se3.QOS)
        se3.SE3Node._send = lambda self, *a: self.pub_jerk.publish(String(data="not a jerk"))
    try:
        rclpy.spin(n)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        n.destroy_node()
        rclpy.try_shutdown()
    if mode == "unclean":
        print("broken: stopped, exiting with 3", flush=True)
        return 3
    return 0


if __name__ == "__main__":
    sys.exit(main())
