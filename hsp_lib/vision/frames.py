"""Checks that a camera frame is something perception can use, with errors that name the problem.

Every entry point of the detector, heading and grid code calls :func:`check_frame` first, so bad
input gives a ``ValueError`` saying what is wrong instead of a traceback from inside numpy, OpenCV
or torch.
"""
from __future__ import annotations

import numpy as np

from .rig import RIG

MIN_STD = 1.5             # a frame flatter than this (grey levels) carries no scene (a dim room at gain 0.1-0.3 has 2-4)
MAX_SATURATED = 0.97      # fraction of pixels clipped at 255 in every channel that marks a blown-out frame
                          # (a rendered floor at gain 1.5 may clip to 90 %; the objects still show)


def check_frame(frame, shape: tuple[int, int] | None = (RIG.image_h, RIG.image_w), content: bool = True) -> np.ndarray:
    """Return ``frame`` if it is an HxWx3 uint8 BGR image (of ``shape`` = (H, W) unless None).

    With ``content`` it also refuses frames that are uniform (all black, all white, one colour) or
    blown out (most pixels saturated). Raises ``ValueError`` naming the problem.
    """
    if not isinstance(frame, np.ndarray):
        raise ValueError(f"frame must be a numpy array (HxWx3 uint8 BGR), got {type(frame).__name__}")
    if frame.ndim == 2 or (frame.ndim == 3 and frame.shape[2] == 1):
        raise ValueError(f"frame is greyscale with shape {frame.shape}; a BGR colour frame HxWx3 is needed "
                         "(the heading algorithm works on colour)")
    if frame.ndim != 3 or frame.shape[2] != 3:
        raise ValueError(f"frame has shape {frame.shape}; expected HxWx3 (BGR)")
    if frame.dtype != np.uint8:
        raise ValueError(f"frame has dtype {frame.dtype}; expected uint8 (0-255 BGR as cv2.imread gives)")
    if shape is not None and frame.shape[:2] != tuple(shape):
        raise ValueError(f"frame is {frame.shape[1]}x{frame.shape[0]} px; expected {shape[1]}x{shape[0]} "
                         "(resize real frames to the rig's 800x600 first)")
    if content:
        sub = frame[::4, ::4]
        if float(sub.std()) < MIN_STD:
            raise ValueError(f"frame is uniform (mean grey {float(sub.mean()):.0f}, std {float(sub.std()):.2f}): "
                             "black, white or covered camera")
        sat = float(np.mean(np.all(sub == 255, axis=2)))
        if sat > MAX_SATURATED:
            raise ValueError(f"frame is saturated: {sat:.0%} of pixels are 255 in every channel (overexposed)")
    return frame
