#!/usr/bin/env python3
"""A standard-library-only client for the overcam pose server (`overcam localize --serve`).

The server sends one JSON line per tracker update (the same object `overcam localize` prints):

    {"frame": 12, "t": 0.4, "world_visible": true,
     "robots": [{"id": 1, "x": 0.41, "y": 0.29, "z": 0.06, "yaw": 0.85,
                 "age_ms": 31.0, "stale": false, "seen": true}], ...}

and answers odometry requests, one per line, in order:

    -> {"robot": 1, "odom": {"x": 0.10, "y": 0.02, "yaw": 0.30}}
    <- {"reply": "odom", "robot": 1, "world": {"x", "y", "yaw"}, "r": .., "vd": [x, y],
        "odom_in_world": {"x", "y", "yaw"}, ...}
    <- {"error": "robot 7 is not currently seen (never seen)", "robot": 7}

Usage, the way a robot program would use it:

    from overcam_client import OvercamClient
    with OvercamClient("127.0.0.1", 7878) as cam:
        state = cam.wait_for_robot(1)            # latest update in which robot 1 is fresh
        reply = cam.send_odometry(1, x, y, yaw)  # your odometry pose, same instant
        conv = Conversion.from_reply(reply)      # r and Vd
        world = conv.to_world(x2, y2, yaw2)      # later odometry poses, in the world frame

Metres and radians throughout; yaw counter-clockwise positive.
"""

import json
import math
import queue
import socket
import threading
import time


def wrap_angle(a):
    """Wraps an angle (radians) to (-pi, pi]."""
    w = math.fmod(a, 2.0 * math.pi)
    if w <= -math.pi:
        w += 2.0 * math.pi
    elif w > math.pi:
        w -= 2.0 * math.pi
    return w


class OvercamError(Exception):
    """The server answered a request with an error line."""


class Conversion:
    """The odometry <-> world conversion: world = R(r) * odom + Vd, yaw_w = yaw_c + r."""

    def __init__(self, r, vd):
        self.r = float(r)
        self.vd = (float(vd[0]), float(vd[1]))

    @classmethod
    def from_reply(cls, reply):
        """The conversion an odometry reply carries."""
        return cls(reply["r"], reply["vd"])

    @classmethod
    def from_pair(cls, world, odom):
        """The conversion from a simultaneous (x, y, yaw) pair, computed here."""
        r = wrap_angle(world[2] - odom[2])
        c, s = math.cos(r), math.sin(r)
        vd = (world[0] - (c * odom[0] - s * odom[1]), world[1] - (s * odom[0] + c * odom[1]))
        return cls(r, vd)

    def to_world(self, x, y, yaw):
        """An odometry pose in the world frame, (x, y, yaw)."""
        c, s = math.cos(self.r), math.sin(self.r)
        return (c * x - s * y + self.vd[0], s * x + c * y + self.vd[1], wrap_angle(yaw + self.r))

    def to_odom(self, x, y, yaw):
        """A world pose in the odometry frame, (x, y, yaw)."""
        c, s = math.cos(self.r), math.sin(self.r)
        dx, dy = x - self.vd[0], y - self.vd[1]
        return (c * dx + s * dy, -s * dx + c * dy, wrap_angle(yaw - self.r))


class OvercamClient:
    """A connection to the pose server. A background thread reads every line: updates keep
    the latest state (`latest()`), replies go to the request waiting for them."""

    def __init__(self, host="127.0.0.1", port=7878, timeout=5.0):
        self.timeout = timeout
        self._sock = socket.create_connection((host, int(port)), timeout=timeout)
        self._sock.settimeout(None)
        self._file = self._sock.makefile("rb")
        self._lock = threading.Condition()
        self._latest = None
        self._updates = 0
        self._replies = queue.Queue()
        self._send_lock = threading.Lock()
        self._closed = False
        self._reader = threading.Thread(target=self._read_loop, daemon=True)
        self._reader.start()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        """Closes the connection."""
        self._closed = True
        try:
            self._sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        self._sock.close()

    def _read_loop(self):
        try:
            for raw in self._file:
                try:
                    msg = json.loads(raw)
                except ValueError:
                    continue
                if "reply" in msg or "error" in msg:
                    self._replies.put(msg)
                else:
                    with self._lock:
                        self._latest = msg
                        self._updates += 1
                        self._lock.notify_all()
        except OSError:
            pass
        finally:
            with self._lock:
                self._closed = True
                self._lock.notify_all()
            self._replies.put(None)

    def latest(self):
        """The latest update (a dict), or None before the first one."""
        with self._lock:
            return self._latest

    def updates(self):
        """How many updates arrived so far."""
        with self._lock:
            return self._updates

    def next_update(self, timeout=None):
        """Waits for the next update and returns it (None on timeout or disconnect)."""
        deadline = time.monotonic() + (self.timeout if timeout is None else timeout)
        with self._lock:
            seen = self._updates
            while self._updates == seen and not self._closed:
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._lock.wait(left)
            return self._latest if self._updates != seen else None

    def wait_for_robot(self, robot, timeout=None):
        """Waits for an update in which `robot` is seen and fresh; returns (update, robot)."""
        deadline = time.monotonic() + (self.timeout if timeout is None else timeout)
        while time.monotonic() < deadline:
            state = self.next_update(deadline - time.monotonic())
            if state is None:
                break
            for r in state.get("robots", []):
                if r["id"] == robot and r.get("seen") and not r["stale"]:
                    return state, r
        raise TimeoutError(f"robot {robot} not seen within the timeout")

    def request(self, obj, timeout=None):
        """Sends one request object and returns the server's reply (a dict)."""
        with self._send_lock:
            self._sock.sendall((json.dumps(obj) + "\n").encode())
            try:
                reply = self._replies.get(timeout=self.timeout if timeout is None else timeout)
            except queue.Empty:
                raise TimeoutError("no reply from the server") from None
        if reply is None:
            raise ConnectionError("the server closed the connection")
        return reply

    def send_odometry(self, robot, x, y, yaw):
        """Sends the robot's odometry pose (metres, radians) taken now; returns the reply:
        the robot's world pose, the conversion `r`/`vd` and `odom_in_world`. Raises
        OvercamError when the server answers with an error (robot not seen)."""
        reply = self.request({"robot": robot, "odom": {"x": x, "y": y, "yaw": yaw}})
        if "error" in reply:
            raise OvercamError(reply["error"])
        return reply


if __name__ == "__main__":
    import sys

    host, _, port = (sys.argv[1] if len(sys.argv) > 1 else "127.0.0.1:7878").rpartition(":")
    robot = int(sys.argv[2]) if len(sys.argv) > 2 else 1
    with OvercamClient(host or "127.0.0.1", int(port)) as cam:
        state, r = cam.wait_for_robot(robot)
        print(f"frame {state['frame']}: robot {robot} at x={r['x']:.4f} y={r['y']:.4f} "
              f"yaw={math.degrees(r['yaw']):.2f} deg")
        reply = cam.send_odometry(robot, 0.0, 0.0, 0.0)
        print(f"odometry origin in the world: vd={reply['vd']}, r={math.degrees(reply['r']):.2f} deg")
