"""Could a fiducial marker do the plate code's job? ArUco 4x4 markers at the sizes a 16 cm plate allows.

    python bench/plate_marker_check.py

Renders OpenCV's smallest dictionary (DICT_4X4_50: 4x4 bits inside a one-module border, 6x6
modules) on a white plate at the rig's scale (3.81 px/cm), turned at random, with sensor noise
(sigma 3), then blurred (sigma 1 px: the kit's randomisation blurs 0.5-1.5 px) and JPEG-compressed
(quality 60), and counts the frames OpenCV's ArucoDetector decodes. Beside the heading triangle a
plate has room for about 3.7 cm (14 px); ``docs/perception.md`` (Several robots in view) says why
the kit uses a colour code instead. A benchmark, not a test.
"""
from __future__ import annotations

import cv2
import numpy as np

PX_PER_CM = 800 / 210


def decoded(side_px: int, blur: float, jpeg: int, n: int = 40, seed: int = 0) -> int:
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    det = cv2.aruco.ArucoDetector(d, cv2.aruco.DetectorParameters())
    rng = np.random.default_rng(seed)
    ok = 0
    for k in range(n):
        mid = k % 50
        big = cv2.aruco.generateImageMarker(d, mid, 600)
        big = cv2.copyMakeBorder(big, 100, 100, 100, 100, cv2.BORDER_CONSTANT, value=235)   # the white plate
        rot = cv2.getRotationMatrix2D((400, 400), float(rng.uniform(0, 360)), 1.0)
        big = cv2.warpAffine(big, rot, (800, 800), borderValue=235)
        s = int(round(side_px * 800 / 600))
        img = cv2.resize(big, (s, s), interpolation=cv2.INTER_AREA).astype(np.float32)
        canvas = np.full((200, 200), 150, np.float32)
        o = 100 - s // 2
        canvas[o:o + s, o:o + s] = img
        if blur:
            canvas = cv2.GaussianBlur(canvas, (0, 0), blur)
        canvas += rng.normal(0, 3, canvas.shape)
        u8 = np.clip(canvas, 0, 255).astype(np.uint8)
        if jpeg:
            u8 = cv2.imdecode(cv2.imencode(".jpg", u8, [cv2.IMWRITE_JPEG_QUALITY, jpeg])[1], cv2.IMREAD_GRAYSCALE)
        _, ids, _ = det.detectMarkers(u8)
        ok += int(ids is not None and mid in ids.ravel())
    return ok


def main() -> None:
    for side in (14, 20, 28, 40):
        for blur, jpeg in ((0.0, 0), (1.0, 0), (1.0, 60)):
            print(f"marker {side} px ({side / PX_PER_CM:.1f} cm, {side / 6:.1f} px per module), blur {blur}, "
                  f"jpeg {jpeg or 'none'}: decoded {decoded(side, blur, jpeg)}/40")


if __name__ == "__main__":
    main()
