"""The paper's physical rig as data (Section 5, Figures 16-17): camera frame, floor scale, robot, target, plots.

One frozen :class:`Rig` holds every physical constant the perception code, the simulated camera and
robot, and the live loop share; :data:`RIG` is the paper's. The real-hardware path (camera, detector,
heading, grid plot, live loop) reads its constants here and never imports the renderer
(:mod:`hsp_lib.vision.scene`) for them.

Conventions (every perception module uses them): floor positions in cm from the top-left corner of
the view, x right, y down (the image axes); pixels (x, y) = (column, row); headings in degrees,
0 = +x, clockwise in the image.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Rig:
    """The camera, the floor it sees, the robot and the target marker."""

    image_w: int = 800
    """Frame width in px (the paper's IP camera; other sizes are resized to this)."""
    image_h: int = 600
    """Frame height in px."""
    view_w_cm: float = 210.0
    """Floor width the frame covers, cm (camera 180 cm above the floor, 2.1 x 1.6 m in view)."""
    robot_diameter_cm: float = 16.0
    """Diameter of the robot's round plate: the ruler of equation (2)."""
    target_side_cm: float = 14.0
    """Side of the square target marker."""
    cell_cm: float = 30.0
    """Side of one plot of the grid (one forward action of the policy)."""
    triangle_uv: tuple[tuple[float, float], ...] = ((0.85, 0.0), (-0.50, -0.45), (-0.50, 0.45))
    """The heading triangle in units of the plate radius, robot frame (u forward, v right): apex 0.85 R
    ahead, base 0.5 R behind and 0.9 R wide, so the base is the shortest side (the paper's Stage-7)
    and the plate centre lies inside it."""

    @property
    def px_per_cm(self) -> float:
        """Image scale, isotropic: 800 px / 210 cm = 3.81 px/cm."""
        return self.image_w / self.view_w_cm

    @property
    def view_h_cm(self) -> float:
        """Floor height the frame covers (157.5 cm)."""
        return self.image_h / self.px_per_cm

    @property
    def image_wh(self) -> tuple[int, int]:
        return self.image_w, self.image_h

    @property
    def robot_radius_cm(self) -> float:
        return self.robot_diameter_cm / 2

    @property
    def triangle_area_r2(self) -> float:
        """Area of the heading triangle in units of R^2 (shoelace formula; 0.6075 for the paper's rig)."""
        (x0, y0), (x1, y1), (x2, y2) = self.triangle_uv
        return abs((x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)) / 2

    def cm_to_px(self, x_cm: float, y_cm: float, scale: float = 1.0) -> tuple[float, float]:
        """Floor cm to image px; ``scale`` (a camera height change) zooms about the image centre."""
        s = self.px_per_cm * scale
        return (self.image_w / 2 + (x_cm - self.view_w_cm / 2) * s, self.image_h / 2 + (y_cm - self.view_h_cm / 2) * s)


RIG = Rig()
"""The paper's rig."""
