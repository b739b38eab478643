#!/usr/bin/env python3
"""Checks a running `overcam localize --synthetic --serve HOST:PORT` with the client.

    python3 examples/python/test_client.py 127.0.0.1:7878

Tolerances (the arena truth is in every update and reply):
- POSITION_TOL_M = 0.01: world positions within 1 cm of the truth;
- YAW_TOL_RAD = 2 degrees: world headings within 2 degrees;
- EXACT_TOL = 1e-9: r/Vd converted odometry equals the reported world pose (float rounding).
"""

import math
import os
import sys
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from overcam_client import Conversion, OvercamClient, OvercamError, wrap_angle  # noqa: E402

POSITION_TOL_M = 0.01
YAW_TOL_RAD = math.radians(2.0)
EXACT_TOL = 1e-9
ROBOT = 1
ADDRESS = ("127.0.0.1", 7878)


class ClientTest(unittest.TestCase):
    def setUp(self):
        self.cam = OvercamClient(*ADDRESS, timeout=30.0)

    def tearDown(self):
        self.cam.close()

    def assert_near_truth(self, pose, truth, what):
        d = math.hypot(pose["x"] - truth["x"], pose["y"] - truth["y"])
        dyaw = abs(wrap_angle(pose["yaw"] - truth["yaw"]))
        self.assertLess(d, POSITION_TOL_M, f"{what}: {pose} vs truth {truth}: {d * 1000:.2f} mm")
        self.assertLess(dyaw, YAW_TOL_RAD, f"{what}: yaw off by {math.degrees(dyaw):.2f} deg")

    def test_updates_are_close_to_the_truth(self):
        checked = 0
        for _ in range(3):
            state, robot = self.cam.wait_for_robot(ROBOT)
            self.assertIn("truth", robot, state)
            self.assertTrue(state["world_visible"])
            self.assert_near_truth(robot, robot["truth"], f"frame {state['frame']}")
            checked += 1
        self.assertEqual(checked, 3)

    def test_odometry_replies_carry_a_consistent_conversion(self):
        odoms = [(0.0, 0.0, 0.0), (0.12, -0.34, 1.1), (-1.5, 2.25, -2.9)]
        for x, y, yaw in odoms:
            self.cam.wait_for_robot(ROBOT)
            reply = self.cam.send_odometry(ROBOT, x, y, yaw)
            self.assertEqual(reply["robot"], ROBOT)
            world = reply["world"]
            self.assertIn("truth", reply)
            self.assert_near_truth(world, reply["truth"], f"reply for frame {reply['frame']}")
            conv = Conversion.from_reply(reply)
            # The conversion computed independently from the pair agrees with the server's.
            mine = Conversion.from_pair((world["x"], world["y"], world["yaw"]), (x, y, yaw))
            self.assertAlmostEqual(conv.r, mine.r, delta=EXACT_TOL)
            self.assertAlmostEqual(conv.vd[0], mine.vd[0], delta=EXACT_TOL)
            self.assertAlmostEqual(conv.vd[1], mine.vd[1], delta=EXACT_TOL)
            # Converting the odometry pose with r/Vd gives back the reported world pose.
            wx, wy, wyaw = conv.to_world(x, y, yaw)
            self.assertAlmostEqual(wx, world["x"], delta=EXACT_TOL)
            self.assertAlmostEqual(wy, world["y"], delta=EXACT_TOL)
            self.assertAlmostEqual(wrap_angle(wyaw - world["yaw"]), 0.0, delta=EXACT_TOL)
            for k in ("x", "y"):
                self.assertAlmostEqual(reply["odom_in_world"][k], world[k], delta=EXACT_TOL)
            # And back again.
            ox, oy, oyaw = conv.to_odom(wx, wy, wyaw)
            self.assertAlmostEqual(ox, x, delta=EXACT_TOL)
            self.assertAlmostEqual(oy, y, delta=EXACT_TOL)
            self.assertAlmostEqual(wrap_angle(oyaw - yaw), 0.0, delta=EXACT_TOL)

    def test_unknown_robot_and_malformed_requests_get_errors(self):
        with self.assertRaises(OvercamError) as ctx:
            self.cam.send_odometry(42, 0.0, 0.0, 0.0)
        self.assertIn("robot 42", str(ctx.exception))
        reply = self.cam.request({"robot": "one"})
        self.assertIn("error", reply)
        # The connection is still up.
        self.cam.wait_for_robot(ROBOT)
        self.assertEqual(self.cam.send_odometry(ROBOT, 0.0, 0.0, 0.0)["reply"], "odom")

    def test_absurd_odometry_is_refused_by_name(self):
        # Beyond 1e6 m or 1e6 rad the conversion's answer would be meaningless: an error, not
        # a reply.
        for (x, y, yaw), fragment in [
            ((1e308, 0.0, 0.0), "odometry pose x = 1e308"),
            ((0.0, 0.0, 1e300), "odometry pose yaw = 1e300"),
        ]:
            self.cam.wait_for_robot(ROBOT)
            with self.assertRaises(OvercamError) as ctx:
                self.cam.send_odometry(ROBOT, x, y, yaw)
            self.assertIn("bad odometry: " + fragment, str(ctx.exception))
        self.assertEqual(self.cam.send_odometry(ROBOT, 0.0, 0.0, 0.0)["reply"], "odom")


if __name__ == "__main__":
    if len(sys.argv) > 1 and ":" in sys.argv[1]:
        host, _, port = sys.argv.pop(1).rpartition(":")
        ADDRESS = (host, int(port))
    unittest.main(verbosity=2)
