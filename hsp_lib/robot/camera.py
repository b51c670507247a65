"""Camera sources behind one interface: ``read()`` returns an 800x600 BGR frame or raises CameraError.

- :class:`OpenCVCamera`: ``cv2.VideoCapture`` on a device index (``"0"``), a video or image file,
  or an RTSP/HTTP URL (the paper's IP camera). Frames of another size are resized to the rig's
  800x600 (the detector and grid code expect it).
- :class:`SimCamera`: renders the simulated robot's true pose (the pose file the simulator
  publishes) and the target with :func:`hsp_lib.vision.scene.render`; it can drop frames or return black
  ones at set rates, the faults the live run must survive. With ``hidden_camera`` it sees the floor
  through a camera tilted off vertical, hung at the wrong height and with a wide-angle lens's
  barrel distortion, all drawn from its seed and hidden from the kit (``camera_model`` holds it, for
  checks only), and it can show the printed calibration board (:meth:`SimCamera.show_board`). It
  can switch on a harsher condition family of :mod:`hsp_lib.vision.stress` (``stress="dark"``, ...),
  also through a hidden camera. ``boxes`` (floor cm, of ``box_spec``) stand on the floor in every
  frame (:func:`hsp_lib.vision.boxes.overlay`, seen through the same camera).

``open_camera("sim", ...)`` or ``open_camera("rtsp://...")`` picks one.
"""
from __future__ import annotations

import json
import time
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np

from ..vision.rig import RIG

if TYPE_CHECKING:
    from ..vision import scene


class CameraError(RuntimeError):
    """No usable frame from the camera (gone, dropped, unreadable); the message names the source."""


class OpenCVCamera:
    def __init__(self, source: str | int, size=RIG.image_wh):
        self.source = source
        src = int(source) if isinstance(source, str) and source.isdigit() else source
        self.cap = cv2.VideoCapture(src)
        if not self.cap.isOpened():
            raise CameraError(f"camera {source!r}: cannot open (no such device, file or stream)")
        self.size = size

    def read(self) -> np.ndarray:
        ok, frame = self.cap.read()
        if not ok or frame is None:
            raise CameraError(f"camera {self.source!r}: no frame (stream ended or camera unplugged)")
        if frame.ndim == 3 and frame.shape[1::-1] != tuple(self.size):
            frame = cv2.resize(frame, self.size, interpolation=cv2.INTER_AREA)
        return frame

    def close(self):
        self.cap.release()


def hidden_camera_model(seed: int = 0, tilt_max_deg: float = 8.0) -> scene.CameraModel:
    """The hidden real-rig camera ``SimCamera(seed=seed, hidden_camera=True, tilt_max_deg=...)``
    sees through (:func:`hsp_lib.vision.scene.sample_camera`): what notebook 06 calibrates from the
    board with its ``floor_camera_seed`` and what notebook 07's simulated camera is by default."""
    from ..vision import scene  # the renderer: only the simulated camera needs it
    return scene.sample_camera(np.random.default_rng([seed, 23]), tilt_max_deg=tilt_max_deg)


class SimCamera:
    """Renders what the top-view camera would see of the simulated robot.

    ``pose_file``: the simulator's published pose; ``target_cm``: (x, y) of the target marker (None: no target in view);
    ``conditions``: a :class:`hsp_lib.vision.scene.Conditions` draw (fixed for the session, like a real
    room); ``p_drop`` / ``p_black``: probabilities that a read raises CameraError / returns a
    black frame; ``hidden_camera``: the camera is a real rig's (tilt up to ``tilt_max_deg``, height
    error, barrel distortion; :func:`hsp_lib.vision.scene.sample_camera` from ``seed``), or
    ``camera_model`` gives one (default: the perfect camera, the renders as before);
    ``stress``: a :data:`hsp_lib.vision.stress.FAMILIES` name (None: none): every frame
    then shows that family's condition, drawn anew per frame from ``seed`` and the frame count (a
    cable or a highlight in another place each frame, as a re-measurement would see), with the
    family's own conditions instead of ``conditions``; the robot and the target are where they truly are;
    ``stress_p``: the probability that a frame shows the family (a hand or a cable that comes and
    goes; 1.0: every frame), else the frame is rendered with ``conditions``; ``boxes``: (x, y) cm
    of boxes of ``box_spec`` (:class:`hsp_lib.vision.boxes.BoxSpec`, None: the kit's) on the floor.
    """

    def __init__(self, pose_file, target_cm, conditions: scene.Conditions | None = None,
                 p_drop: float = 0.0, p_black: float = 0.0, seed: int = 0, hidden_camera: bool = False,
                 tilt_max_deg: float = 8.0, camera_model: scene.CameraModel | None = None,
                 stress: str | None = None, stress_p: float = 1.0, boxes=(), box_spec=None):
        from ..vision import boxes as box_mod
        from ..vision import scene  # the renderer: only the simulated camera needs it
        self._scene = scene
        self.pose_file = Path(pose_file)
        self.target = None if target_cm is None else tuple(float(v) for v in target_cm)
        self.cond = conditions or scene.Conditions()
        self.p_drop, self.p_black = p_drop, p_black
        self.rng = np.random.default_rng([seed, 17])
        self.counts = {"frames": 0, "dropped": 0, "black": 0}
        self.last_truth: scene.Truth | None = None
        if hidden_camera and camera_model is None:
            camera_model = hidden_camera_model(seed, tilt_max_deg)
        self.camera_model = camera_model
        self.boxes = [tuple(float(v) for v in b) for b in boxes]
        self._overlay = box_mod.overlay(self.boxes, box_spec or box_mod.BOX, camera_model) if self.boxes else None
        self.board: tuple | None = None      # (Board, BoardPose) shown instead of the robot, or None
        self.stress, self.seed, self.stress_p = stress, int(seed), float(stress_p)
        if not 0.0 <= self.stress_p <= 1.0:
            raise ValueError(f"simulated camera: stress_p must be a probability in [0, 1], got {stress_p!r}")
        if stress is not None:
            from ..vision import stress as stress_mod
            self._stress_mod = stress_mod
            stress_mod.check_family(stress)

    def true_pose(self) -> scene.Pose:
        for _ in range(20):
            try:
                d = json.loads(self.pose_file.read_text())
                return self._scene.Pose(d["x"], d["y"], d["heading"])
            except FileNotFoundError:
                raise CameraError(f"simulated camera: pose file {self.pose_file} is gone (simulator ended?)") from None
            except (json.JSONDecodeError, KeyError):
                time.sleep(0.002)            # caught mid-replace; read again
        raise CameraError(f"simulated camera: pose file {self.pose_file} is unreadable")

    def read(self) -> np.ndarray:
        self.counts["frames"] += 1
        if self.board is not None:           # the board on the floor: no robot in view, no pose file needed
            return self._scene.render_board(self.board[0], self.board[1], self.camera_model, seed=self.counts["frames"])
        pose = self.true_pose()
        u = self.rng.random()
        if u < self.p_drop:
            self.counts["dropped"] += 1
            raise CameraError("simulated camera: frame dropped")
        if u < self.p_drop + self.p_black:
            self.counts["black"] += 1
            return np.zeros((RIG.image_h, RIG.image_w, 3), np.uint8)
        if self.stress is None or (self.stress_p < 1.0 and self.rng.random() >= self.stress_p):
            frame, self.last_truth = self._scene.render(pose, self.target, self.cond, camera=self.camera_model,
                                                        overlay=self._overlay)
            return frame
        s = self._stress_mod.family_scene(self.stress, self.seed * 100_003 + self.counts["frames"])
        if self._overlay is not None:            # the boxes first, the family's occluders over them
            s = replace(s, overlays=[self._overlay] + list(s.overlays))
        frame, self.last_truth = self._stress_mod.render_scene(s, pose, self.target, camera=self.camera_model)
        return frame

    def show_board(self, board, pose) -> None:
        """From now on the frames show the printed ``board`` (a :class:`hsp_lib.vision.floorcal.Board`)
        at ``pose`` (a :class:`hsp_lib.vision.scene.BoardPose`); ``pose`` None: the rig again."""
        self.board = None if pose is None else (board, pose)

    def close(self):
        pass


def open_camera(spec: str, **sim_kw):
    """``"sim"`` -> SimCamera(**sim_kw); anything else -> OpenCVCamera(spec)."""
    if spec == "sim":
        return SimCamera(**sim_kw)
    return OpenCVCamera(spec)
