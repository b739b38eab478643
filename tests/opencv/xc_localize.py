"""Area `localize`: the OpenCV localization pipelines on the rendered arena frames.

Reads the frames that `cargo run --release -p overcam-tools --bin render_arena -- --out
target/renders/arena` wrote (folder `OVERCAM_ARENA`, default `target/renders/arena`, relative
to the crate root; missing is an error) and writes `poses.json`: per frame, the robot poses
(x, y metres, yaw radians, world frame) of two pipelines that share one detection:

- detection: `cv2.aruco.ArucoDetector(DICT_4X4_50)`, default parameters with
  `CORNER_REFINE_SUBPIX`; pose: `cv2.solvePnP(..., flags=SOLVEPNP_IPPE_SQUARE)` for the world
  marker and each robot (object points in OpenCV's marker order, side from truth.json);
- `script`: the original script's method, camera-frame tvec difference (x, y) and the
  difference of the Euler yaw angles (`atan2(R10, R00)` of each rotation);
- `rigid`: a proper rigid transform, `T_world_robot = T_cam_world⁻¹ · T_cam_robot`, yaw of its
  x axis on the floor.

A frame without the world marker has no pose in either pipeline (OpenCV has no memory of
the world). `tests/localize_truth.rs` scores both against the truth beside overcam's.
"""

import json
import math
import os
import pathlib
import time

import cv2
import numpy as np


def arena_dir() -> pathlib.Path:
    root = pathlib.Path(__file__).resolve().parents[2]
    d = pathlib.Path(os.environ.get("OVERCAM_ARENA", "target/renders/arena"))
    if not d.is_absolute():
        d = root / d
    if not (d / "truth.json").is_file():
        raise FileNotFoundError(
            f"{d}/truth.json is missing: run `cargo run --release -p overcam-tools --bin render_arena -- "
            "--out target/renders/arena` first")
    return d


def marker_points(side):
    h = side / 2.0
    return np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]], dtype=np.float64)


def pose(corners, obj, k, dist):
    ok, rvec, tvec = cv2.solvePnP(obj, corners.reshape(4, 1, 2).astype(np.float64), k, dist,
                                  flags=cv2.SOLVEPNP_IPPE_SQUARE)
    if not ok:
        return None
    r, _ = cv2.Rodrigues(rvec)
    return r, tvec.reshape(3)


def generate(out: pathlib.Path, data: pathlib.Path) -> None:
    del data  # rendered frames only
    src = arena_dir()
    truth = json.loads((src / "truth.json").read_text())
    k = np.array(truth["camera"]["K"], dtype=np.float64).reshape(3, 3)
    dist = np.array(truth["camera"]["dist"], dtype=np.float64)
    obj = marker_points(truth["marker_side_m"])
    world_id = truth["world_marker"]
    robot_ids = [r["id"] for r in truth["robots"]]
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    detector = cv2.aruco.ArucoDetector(
        cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, truth["dictionary"])), params)
    frames = []
    t0 = time.perf_counter()
    for f in truth["frames"]:
        gray = cv2.imread(str(src / f["file"]), cv2.IMREAD_GRAYSCALE)
        if gray is None:
            raise FileNotFoundError(src / f["file"])
        corners, ids, _ = detector.detectMarkers(gray)
        found = {} if ids is None else {int(i): c.reshape(4, 2) for i, c in zip(ids.ravel(), corners)}
        entry = {"file": f["file"], "index": f["index"], "world_seen": world_id in found,
                 "script": {}, "rigid": {}}
        world = pose(found[world_id], obj, k, dist) if world_id in found else None
        if world is not None:
            r_w, t_w = world
            for rid in robot_ids:
                if rid not in found:
                    continue
                robot = pose(found[rid], obj, k, dist)
                if robot is None:
                    continue
                r_r, t_r = robot
                d = t_r - t_w
                yaw = math.atan2(r_r[1, 0], r_r[0, 0]) - math.atan2(r_w[1, 0], r_w[0, 0])
                entry["script"][str(rid)] = [float(d[0]), float(d[1]), yaw]
                r_wr = r_w.T @ r_r
                t_wr = r_w.T @ (t_r - t_w)
                entry["rigid"][str(rid)] = [float(t_wr[0]), float(t_wr[1]),
                                            math.atan2(r_wr[1, 0], r_wr[0, 0])]
        frames.append(entry)
    out.mkdir(parents=True, exist_ok=True)
    (out / "poses.json").write_text(json.dumps({
        "frames": frames,
        "seconds": time.perf_counter() - t0,
        "opencv": cv2.__version__,
    }))
