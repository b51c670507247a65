"""The simulated top-view camera of a simulated fleet: every robot, with its identity on its plate.

:class:`FleetSimCamera` reads each robot's true pose from the pose files a fleet simulator
(:class:`hsp_lib.robot.simrobot.SimRobotProcess` with a list of SimParams) publishes and renders them
with :func:`hsp_lib.vision.fleet_scene.render_fleet`, through a hidden real-rig camera model when
given. Like :class:`hsp_lib.robot.camera.SimCamera` it drops frames or returns black ones at set
rates; ``hand_robot`` puts a hand (the occluder family of :mod:`hsp_lib.vision.stress`, drawn anew
each frame) over that one robot in a share ``hand_p`` of the frames, the others left clear.
A robot the simulator reports switched off is still drawn: it stands where it stopped.
"""
from __future__ import annotations

import json
import math
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..vision import scene, stress
from ..vision.fleet_scene import FleetTruth, render_fleet
from ..vision.rig import RIG
from .camera import CameraError

HAND_SEED_TAG = 91_001
"""First word of the seeds the hand over a robot is drawn from (frame by frame)."""


class FleetSimCamera:
    """Renders the simulated fleet; see the module docstring. ``identities[k]`` is the plate
    identity of the robot whose pose is ``pose_files[k]``."""

    def __init__(self, pose_files: Sequence, identities: Sequence[int], camera_model: scene.CameraModel | None = None,
                 conditions: scene.Conditions | None = None, p_drop: float = 0.0, p_black: float = 0.0,
                 seed: int = 0, hand_robot: int | None = None, hand_p: float = 0.5):
        self.pose_files = [Path(p) for p in pose_files]
        self.identities = [int(i) for i in identities]
        if len(self.pose_files) != len(self.identities):
            raise ValueError(f"fleet camera: {len(self.pose_files)} pose files but {len(self.identities)} identities")
        if hand_robot is not None and hand_robot not in self.identities:
            raise ValueError(f"fleet camera: hand over robot {hand_robot}, which is not in the fleet {self.identities}")
        for k, p in (("p_drop", p_drop), ("p_black", p_black), ("hand_p", hand_p)):
            if not 0.0 <= p <= 1.0:
                raise ValueError(f"fleet camera: {k} must be a probability in [0, 1], got {p!r}")
        self.camera_model, self.cond = camera_model, conditions or scene.Conditions()
        self.p_drop, self.p_black = p_drop, p_black
        self.hand_robot, self.hand_p = hand_robot, hand_p
        self.seed = int(seed)
        self.rng = np.random.default_rng([self.seed, 19])
        self.counts = {"frames": 0, "dropped": 0, "black": 0, "hand": 0}
        self.last_truth: FleetTruth | None = None

    def true_poses(self) -> list[scene.Pose]:
        out = []
        for path in self.pose_files:
            for _ in range(20):
                try:
                    d = json.loads(path.read_text())
                    out.append(scene.Pose(d["x"], d["y"], d["heading"]))
                    break
                except FileNotFoundError:
                    raise CameraError(f"simulated fleet camera: pose file {path} is gone (simulator ended?)") from None
                except (json.JSONDecodeError, KeyError):
                    time.sleep(0.002)            # caught mid-replace; read again
            else:
                raise CameraError(f"simulated fleet camera: pose file {path} is unreadable")
        return out

    def _hand(self, pose: scene.Pose):
        """The occluder family's hand (a draw whose occluder is a hand), drawn at ``pose`` only."""
        k = 0
        while True:
            s = stress.family_scene("occluder", HAND_SEED_TAG * 7 + self.seed * 100_003 + self.counts["frames"] * 31 + k)
            if s.info.get("occluder") == "hand":
                break
            k += 1
        at = np.asarray(scene.cm_to_px(pose.x, pose.y, self.cond.scale))

        def draw(img, truth):
            if np.hypot(*(np.asarray(truth.robot_center) - at)) < 1.0:
                for f in s.overlays:
                    f(img, truth)
        return draw

    def read(self) -> np.ndarray:
        self.counts["frames"] += 1
        poses = self.true_poses()
        u = self.rng.random()
        if u < self.p_drop:
            self.counts["dropped"] += 1
            raise CameraError("simulated fleet camera: frame dropped")
        if u < self.p_drop + self.p_black:
            self.counts["black"] += 1
            return np.zeros((RIG.image_h, RIG.image_w, 3), np.uint8)
        overlays = []
        if self.hand_robot is not None and self.rng.random() < self.hand_p:
            self.counts["hand"] += 1
            overlays.append(self._hand(poses[self.identities.index(self.hand_robot)]))
        frame, self.last_truth = render_fleet(poses, self.identities, None, self.cond, self.camera_model,
                                              overlays=overlays)
        return frame

    def close(self):
        pass


class TruthMonitor:
    """Samples the simulated robots' true poses every ``period_s`` in a thread of its own (started by
    :meth:`start`, ended by :meth:`stop`): ``min_distance_cm`` is the closest two robots' centres came,
    ``collisions`` the samples at which two plates overlapped (centres nearer than a plate's diameter)."""

    def __init__(self, pose_files: Sequence, period_s: float = 0.01):
        import threading

        self.pose_files = [Path(p) for p in pose_files]
        self.period_s = period_s
        self.min_distance_cm = math.inf
        self.collisions = 0
        self.samples = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)

    def _loop(self):
        while not self._stop.is_set():
            try:
                ps = [json.loads(p.read_text()) for p in self.pose_files]
            except (OSError, json.JSONDecodeError):
                time.sleep(self.period_s)
                continue
            self.samples += 1
            hit = False
            for i in range(len(ps)):
                for j in range(i + 1, len(ps)):
                    d = math.hypot(ps[i]["x"] - ps[j]["x"], ps[i]["y"] - ps[j]["y"])
                    self.min_distance_cm = min(self.min_distance_cm, d)
                    hit = hit or d < RIG.robot_diameter_cm
            self.collisions += hit
            time.sleep(self.period_s)

    def start(self) -> TruthMonitor:
        self._thread.start()
        return self

    def stop(self) -> TruthMonitor:
        self._stop.set()
        self._thread.join(5)
        return self
