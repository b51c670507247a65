"""The robot's heading from the top view (Section 5.3, Figure 21) and the turn to a grid direction (Figure 22).

Angle convention (shared by every perception module): heading in degrees in [0, 360), 0 = facing
+x (image right), increasing **clockwise in the image** (y points down): 90 = down, 180 = left,
270 = up. ``round(heading / 90) % 4`` is minigrid's direction index (0 right, 1 down, 2 left, 3 up).
A positive turn is clockwise in the image, which seen from above is a turn to the right.

Two methods with the same output (:class:`HeadingResult`):

- :func:`paper_heading` is the paper's algorithm stage by stage: crop at the detector box, bilateral
  filter, reference colour from the 3x3 pixels at the box centre (the 5th of each sorted channel),
  two-colour image, the first red pixel scanning from the right, left, bottom and top, merge the two
  closest points, apex opposite the shortest side, angle by arctangent. ``stages`` holds each
  stage's image (Figure 21). Two things the paper leaves open are named parameters: what "close to
  the reference" means (``colour_tol``, the largest per-channel difference) and which pixel of the
  first red row/column is "the pixel first detected" (``scan_pick``).
- :func:`robust_heading` does not trust the box centre: it white-balances the crop on the plate
  (median colour of the disc), finds the plate (plate-coloured pixels, holes filled), scores redness
  inside it, thresholds it with Otsu, keeps the blob nearest the disc centre, takes its orientation from second moments (the triangle's symmetry axis is its long
  principal axis) and its sense from the third moment (the tail points to the apex). A triangle
  fitted to the blob gives the corners. It refuses rather than guesses: a blob that does
  not look like the rig's triangle on the plate (area, fill, side ratios, apex angle, the fitted
  triangle's axis against the moments, its place on the plate outline, a second piece: a split
  triangle) gives no heading, the reason starting "refused: " (:class:`TriangleCheck`); a returned
  heading carries a ``confidence`` (the smallest margin the checks left). A triangle an occluder
  (a cable, a hand) or the frame border cuts is measured by its outline instead (:class:`EdgeFit`):
  the rig's triangle, of known shape, fitted to the blob's boundary pixels that have plate just beyond
  them (the boundary along an occluder is ignored), robust to the missing chunk that shifts the
  moments; the same fit measures a blob whose inside is unevenly red (a highlight: the moments and
  the outline disagree) and a blob the shape checks refuse. The fit refuses too little outline seen,
  a hidden leg, a poor fit, red outside or plate inside the fitted triangle. The paper's method is
  kept as printed, without checks.

:func:`direction_correction` is Figure 22: the nearest of the four grid directions, which way to
turn and by how many degrees (and in the robot's 3-degree turning steps, Table 3).
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import cv2
import numpy as np

from .frames import check_frame
from .rig import RIG


@dataclass
class HeadingResult:
    """Heading in degrees (convention above) or None when not found, with the geometry that gave it."""
    heading: float | None
    method: str
    reason: str = ""
    apex: tuple | None = None          # px in the full frame
    base_mid: tuple | None = None
    corners: list = field(default_factory=list)
    stages: dict = field(default_factory=dict)
    confidence: float | None = None
    """In [0, 1] for a returned robust heading: the smallest margin left by the shape checks
    (:class:`TriangleCheck`); None where no check ran (the paper's method, or no heading)."""
    checks: dict = field(default_factory=dict)
    """The measured shape values and their limits (what a refusal's ``reason`` refers to)."""
    refused_heading: float | None = None
    """The heading a refused measurement would have given (for the record only; never to act on)."""

    @property
    def found(self) -> bool:
        return self.heading is not None

    @property
    def refused(self) -> bool:
        """A triangle was measured but failed the shape checks (``reason`` says which)."""
        return self.reason.startswith(REFUSED)


REFUSED = "refused: "


@dataclass(frozen=True)
class TriangleCheck:
    """When a robust heading is refused: the red blob must look like the rig's triangle
    (:data:`hsp_lib.vision.rig.RIG` ``triangle_uv``) on the robot's plate. R is the plate radius
    (half the larger side of the detector's box); every limit is a named tolerance."""

    area_range: tuple[float, float] = (0.7, 1.45)
    """Blob area / the rig triangle's area at this R (0.6075 R^2): outside it the blob is a fragment
    or has merged with something red."""
    fill_min: float = 0.8
    """Blob area / the area of its minimum enclosing triangle: lower means not a filled triangle."""
    leg_ratio_min: float = 0.9
    """Shorter leg / longer leg of the fitted triangle (the rig's is isosceles: 1.0)."""
    base_ratio_range: tuple[float, float] = (0.53, 0.74)
    """Base (shortest side) / longer leg (the rig's: 0.632)."""
    apex_angle_range_deg: tuple[float, float] = (31.0, 43.0)
    """Angle at the apex, opposite the base (the rig's: 36.9 degrees)."""
    axis_agree_deg: float = 3.0
    """The fitted triangle's base-to-apex direction and the moments' heading must agree this well."""
    centre_offset_max: float = 0.35
    """Blob centroid to the plate centre (the detector's centre), in R (the rig's: 0.05 R)."""
    apex_radius_range: tuple[float, float] = (0.55, 1.15)
    """Apex to the plate centre, in R (the rig's: 0.85 R): the apex must lie on the plate's outline."""
    fragment_frac: float = 0.12
    """Another red blob of at least this fraction of the triangle's area within ``fragment_radius``
    of the plate centre means the triangle is split (a cable across it): refused."""
    fragment_radius: float = 0.8
    """In R: where pieces of a split triangle are looked for."""


RIG_TRIANGLE_CHECK = TriangleCheck()


@dataclass(frozen=True)
class EdgeFit:
    """The robust heading of a triangle an occluder cuts: the rig's triangle (its known
    shape, :data:`hsp_lib.vision.rig.RIG` ``triangle_uv``, at a free position, rotation and scale) is
    fitted to the red blob's boundary where plate shows just beyond it, ignoring the boundary that an
    occluder (a cable, a hand: neither plate nor red) or the frame border made. Measured this way: a
    blob whose boundary has at least ``cut_min_px`` such pixels, a triangle in pieces, a blob whose
    moments and enclosing triangle disagree by more than ``outline_disagree_deg``, and (with
    ``refit_refused``) a blob :class:`TriangleCheck` refuses; any other blob keeps the moments and
    :class:`TriangleCheck`. The fit is refused (reason "refused: ...") when too little of the
    triangle's outline is seen or the fitted triangle does not explain the plate and red pixels
    around it. Lengths in px of the crop, fractions of the triangle's outline or area. The defaults
    were chosen on stress-family frames of training seeds only (:func:`hsp_lib.vision.stress.training_seeds`)."""

    visible_px: float = 2.5
    """A boundary pixel is a seen edge when a plate-coloured pixel lies within this distance (an
    anti-aliased edge leaves about one mixed pixel between them)."""
    cut_min_px: int = 2
    """At least this many boundary pixels with no plate near them (or on the frame border): the blob
    is cut and is measured by the fit."""
    inlier_px: float = 1.5
    """Largest distance of a seen edge pixel from the fitted outline that counts as support."""
    support_min: float = 0.4
    """Fraction of the fitted outline's length that its inliers must cover."""
    leg_support_min: float = 0.3
    """Fraction of each of the two legs (they set the heading) that must be covered."""
    rms_max_px: float = 0.7
    """Largest RMS distance of the inliers from the fitted outline."""
    scale_range: tuple[float, float] = (0.85, 1.15)
    """The fitted triangle's size / the size the detector's box implies."""
    red_outside_max: float = 0.025
    """Blob pixels outside the fitted triangle (grown by 2 px), as a fraction of its area: more
    means the blob is not this triangle (merged with something red)."""
    plate_inside_max: float = 0.05
    """Plate-coloured pixels inside the fitted triangle (shrunk by 2 px), as a fraction of its area:
    more means the triangle was fitted where the plate shows."""
    iterations: int = 12
    """Most Gauss-Newton steps (each re-assigns the edge pixels to the nearest side)."""
    start_iterations: int = 3
    """Steps from each of the two starts (the blob's principal axis, both ways) before the one whose
    outline fits the seen edges better is carried on alone."""
    scale_prior: float = 0.05
    """Spread of the scale's prior around the box's size (keeps it defined when a side is hidden; a weak
    prior: it weighs as much as 1 / spread^2 unit residuals)."""
    outline_disagree_deg: float = 1.5
    """A blob that passes :class:`TriangleCheck` but whose enclosing triangle's axis and redness moments
    disagree by more than this is measured by the fit (its inside is not evenly red: a highlight, a
    shadow); on the kit's clean renders they agree within 1 degree (99 %)."""
    refit_refused: bool = True
    """A blob refused by :class:`TriangleCheck` is measured by the fit too (an occluder of the plate's
    colour leaves no hidden edge); the fit's result is returned when it passes the fit's checks."""

    def __post_init__(self):
        for name in ("support_min", "leg_support_min"):
            if not 0.0 <= getattr(self, name) < 1.0:
                raise ValueError(f"EdgeFit.{name} must be in [0, 1), got {getattr(self, name)!r}")
        for name in ("visible_px", "inlier_px", "rms_max_px", "red_outside_max", "plate_inside_max", "scale_prior",
                     "outline_disagree_deg"):
            if not getattr(self, name) > 0:
                raise ValueError(f"EdgeFit.{name} must be positive, got {getattr(self, name)!r}")
        lo, hi = self.scale_range
        if not 0 < lo < 1 < hi:
            raise ValueError(f"EdgeFit.scale_range must be (lo, hi) with 0 < lo < 1 < hi, got {self.scale_range!r}")
        if self.cut_min_px < 0 or not 1 <= self.start_iterations <= self.iterations:
            raise ValueError(f"EdgeFit.cut_min_px must be >= 0 and 1 <= start_iterations <= iterations, got "
                             f"{self.cut_min_px!r}, {self.start_iterations!r}, {self.iterations!r}")


RIG_EDGE_FIT = EdgeFit()

_TRI = np.array(RIG.triangle_uv, float)
_TRI_A = _TRI
_TRI_B = np.roll(_TRI, -1, axis=0)
_TRI_L = np.linalg.norm(_TRI_B - _TRI_A, axis=1)
_TRI_E = (_TRI_B - _TRI_A) / _TRI_L[:, None]
_TRI_N = np.column_stack([_TRI_E[:, 1], -_TRI_E[:, 0]])
_TRI_N *= np.sign(((_TRI_A - _TRI.mean(axis=0)) * _TRI_N).sum(axis=1))[:, None]       # outward normals
_TRI_H = (_TRI_N * _TRI_A).sum(axis=1)                                                # side offsets, in R
_LEGS = [k for k in range(3) if 0 in (k, (k + 1) % 3)]                                # the sides at the apex
_CROSS = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))


def _cut_edge(mask: np.ndarray, plate_seen: np.ndarray, fit: EdgeFit) -> tuple[np.ndarray, np.ndarray]:
    """(hidden, points): the blob's boundary pixels (x, y) and which have no plate within
    ``fit.visible_px`` or lie on the crop's border."""
    m8 = mask.astype(np.uint8)
    ys, xs = np.nonzero(m8 > cv2.erode(m8, _CROSS))
    dist = cv2.distanceTransform((~plate_seen).astype(np.uint8), cv2.DIST_L2, 5)
    h, w = mask.shape
    hidden = (dist[ys, xs] > fit.visible_px) | (xs <= 1) | (ys <= 1) | (xs >= w - 2) | (ys >= h - 2)
    return hidden, np.column_stack([xs, ys]).astype(np.float64)


def _rot(t: float) -> np.ndarray:
    return np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])


def _assign(pts, t, c, rs):
    """Each point's nearest side of the template at (t, c, rs = R x scale), its signed distance (px) and place along it."""
    M = _rot(t)
    q = ((pts - c) @ M) / rs
    d = q[:, None, :] - _TRI_A[None]
    lam = np.clip(d[..., 0] * _TRI_E[:, 0] + d[..., 1] * _TRI_E[:, 1], 0.0, _TRI_L)
    gx, gy = d[..., 0] - lam * _TRI_E[:, 0], d[..., 1] - lam * _TRI_E[:, 1]
    k = np.argmin(gx * gx + gy * gy, axis=1)
    nw = _TRI_N @ M.T
    res = ((pts - c) * nw[k]).sum(axis=1) - rs * _TRI_H[k]
    return k, res, lam[np.arange(len(pts)), k], nw


def _fit_template(pts: np.ndarray, t: float, c: np.ndarray, s: float, r: float, fit: EdgeFit, it0: int, it1: int):
    """Gauss-Newton steps ``it0``..``it1`` fitting the rig's triangle outline (heading t rad, plate
    centre c px, scale s of the box's R) to ``pts``; returns (t, c, s, converged)."""
    c = np.asarray(c, float).copy()
    for it in range(it0, it1):
        k, res, _, nw = _assign(pts, t, c, r * s)
        a = np.abs(res)
        cut = 3.0 * fit.inlier_px if it >= 2 else 4.0 * r               # Huber, then outliers dropped
        w = np.where(a <= fit.inlier_px, 1.0, fit.inlier_px / np.maximum(a, 1e-9)) * (a <= cut)
        if w.sum() < 6:
            return t, c, s, True
        n = nw[k]
        dx, dy = pts[:, 0] - c[0], pts[:, 1] - c[1]
        J = np.column_stack([-n[:, 0], -n[:, 1], -n[:, 1] * dx + n[:, 0] * dy, -r * _TRI_H[k]])
        JtW = J.T * w
        A = JtW @ J
        g = JtW @ res
        ps = 1.0 / fit.scale_prior ** 2                                    # prior on s: about 1 / spread^2 edge pixels' worth
        A[3, 3] += ps
        g[3] += ps * (s - 1.0)
        A[np.diag_indices(4)] += 1e-9
        try:
            step = np.linalg.solve(A, -g)
        except np.linalg.LinAlgError:
            return t, c, s, True
        step[2] = np.clip(step[2], -0.35, 0.35)
        c += step[:2]
        t += float(step[2])
        s = float(np.clip(s + step[3], 0.5, 1.5))
        if np.abs(step[:2]).max() < 0.02 and abs(step[2]) < 3e-4 and abs(step[3]) < 3e-4:
            return t, c, s, True
    return t, c, s, False


def _edge_fit_heading(frame, crop_box, mask, plate_seen, cut, pc, r_plate, ck: TriangleCheck, fit: EdgeFit,
                      merged: int, fragments: int, keep_stages: bool, plate_region, u8) -> HeadingResult:
    """The heading of a cut triangle from its seen edges (:class:`EdgeFit`), with its checks."""
    x0, y0, x1, y1 = crop_box
    off = np.array([x0, y0], float)
    hidden, pts = cut
    seen = pts[~hidden]
    if len(seen) < 10:
        return HeadingResult(None, "robust", REFUSED + "too little of the triangle's outline is seen (an occluder)",
                             checks={"values": {"fit": 1.0, "seen_px": float(len(seen)), "merged": float(merged)}})
    # starts: the pieces' principal axis both ways, centred so the template's centroid is theirs
    ys, xs = np.nonzero(mask)
    mx, my = xs.mean(), ys.mean()
    dx, dy = xs - mx, ys - my
    th = 0.5 * np.arctan2(2 * (dx * dy).mean(), (dx * dx).mean() - (dy * dy).mean())
    best = None
    tri_c = _TRI.mean(axis=0)
    for t0 in (th, th + np.pi):          # a few steps from each, then the better one to convergence
        a0 = np.array([np.cos(t0), np.sin(t0)])
        b0 = np.array([-a0[1], a0[0]])
        c0 = np.array([mx, my]) - r_plate * (tri_c[0] * a0 + tri_c[1] * b0)
        t, cc, s, done = _fit_template(seen, float(t0), c0, 1.0, r_plate, fit, 0, fit.start_iterations)
        res = _assign(seen, t, cc, r_plate * s)[1]
        cost = float(np.minimum(res ** 2, (2 * fit.inlier_px) ** 2).sum())
        if best is None or cost < best[0]:
            best = (cost, t, cc, s, done)
    assert best is not None
    _, t, cc, s, done = best
    if not done:
        t, cc, s, _ = _fit_template(seen, t, cc, s, r_plate, fit, fit.start_iterations, fit.iterations)
    k, res, lam, _ = _assign(seen, t, cc, r_plate * s)
    heading = float(np.degrees(t) % 360.0)
    M = _rot(t)
    verts = cc + r_plate * s * (_TRI @ M.T)
    inl = np.abs(res) <= fit.inlier_px
    rs = r_plate * s
    cover = np.zeros(3)
    for j in range(3):
        sel = inl & (k == j)
        cover[j] = len(np.unique(np.floor(lam[sel] * rs))) / max(_TRI_L[j] * rs, 1.0)
    cover = np.minimum(cover, 1.0)
    support = float((cover * _TRI_L).sum() / _TRI_L.sum())
    rms = float(np.sqrt(np.mean(res[inl] ** 2))) if inl.any() else float("inf")
    tri_mask = np.zeros(mask.shape, np.uint8)
    cv2.fillPoly(tri_mask, [np.round(verts * 16).astype(np.int32)], 1, cv2.LINE_8, shift=4)
    t_area = RIG.triangle_area_r2 * rs ** 2
    k5 = np.ones((5, 5), np.uint8)
    red_out = float((mask & ~cv2.dilate(tri_mask, k5).astype(bool)).sum()) / t_area
    plate_in = float((plate_seen & cv2.erode(tri_mask, k5).astype(bool)).sum()) / t_area
    centroid = verts.mean(axis=0)
    vals = {"fit": 1.0, "merged": float(merged), "seen_px": float(len(seen)), "hidden_px": float(hidden.sum()),
            "support": support, "leg_support": float(cover[_LEGS].min()), "rms_px": rms, "scale": s,
            "red_outside": red_out, "plate_inside": plate_in,
            "centre_offset": float(np.linalg.norm(centroid - pc)) / r_plate,
            "apex_radius": float(np.linalg.norm(verts[0] - pc)) / r_plate, "fragments": float(fragments)}
    margins = {"support": (support - fit.support_min) / (1.0 - fit.support_min),
               "leg_support": (vals["leg_support"] - fit.leg_support_min) / (1.0 - fit.leg_support_min),
               "rms_px": 1.0 - rms / fit.rms_max_px,
               "scale": _margin(s, *fit.scale_range),
               "red_outside": 1.0 - red_out / fit.red_outside_max,
               "plate_inside": 1.0 - plate_in / fit.plate_inside_max,
               "centre_offset": 1.0 - vals["centre_offset"] / ck.centre_offset_max,
               "apex_radius": _margin(vals["apex_radius"], *ck.apex_radius_range),
               "fragments": 1.0 if not fragments else -1.0}
    names = {"support": "only {v:.2f} of the triangle's outline seen (an occluder)",
             "leg_support": "a leg of the triangle mostly hidden ({v:.2f} seen)",
             "rms_px": "the seen edges fit the rig's triangle badly (rms {v:.1f} px)",
             "scale": "fitted triangle {v:.2f} x the box's size",
             "red_outside": "red outside the fitted triangle ({v:.2f} of its area)",
             "plate_inside": "plate inside the fitted triangle ({v:.2f} of its area)",
             "centre_offset": "triangle {v:.2f} R off the plate centre",
             "apex_radius": "apex {v:.2f} R from the plate centre (rig: 0.85)",
             "fragments": "triangle split ({v:.0f} more pieces)"}
    failed = [q for q, m in margins.items() if not m >= 0]
    why = "; ".join(names[q].format(v=vals[q]) for q in failed)
    conf = 0.0 if failed else float(np.clip(min(margins.values()), 0.0, 1.0))
    apex = verts[0] + off
    base_mid = (verts[1] + verts[2]) / 2 + off
    corners = [tuple(v + off) for v in verts]
    stages: dict = {}
    if keep_stages:
        stages["crop"] = frame[y0:y1, x0:x1].copy()
        stages["plate"] = (plate_region * 255).astype(np.uint8)
        stages["redness"] = u8
        stages["mask"] = (mask * 255).astype(np.uint8)
        vis = frame[y0:y1, x0:x1].copy()
        for p, hdn in zip(pts.astype(int), hidden):
            vis[p[1], p[0]] = (255, 0, 255) if hdn else (0, 255, 255)
        cv2.polylines(vis, [np.round(verts).astype(np.int32)], True, (0, 255, 0), 1)
        stages["fitted"] = vis
    checks = {"values": vals, "margins": margins}
    if why:
        return HeadingResult(None, "robust", REFUSED + why, tuple(apex), tuple(base_mid), corners, stages, None,
                             checks, heading)
    return HeadingResult(heading, "robust", "", tuple(apex), tuple(base_mid), corners, stages, conf, checks)


def _check_box(box, frame) -> tuple[int, int, int, int]:
    try:
        x0, y0, x1, y1 = (float(v) for v in box)
    except (TypeError, ValueError):
        raise ValueError(f"box must be (x0, y0, x1, y1) in px, got {box!r}") from None
    if not all(np.isfinite([x0, y0, x1, y1])):
        raise ValueError(f"box {box!r} has non-finite values")
    h, w = frame.shape[:2]
    ix0, iy0 = max(0, int(np.floor(x0))), max(0, int(np.floor(y0)))
    ix1, iy1 = min(w, int(np.ceil(x1))), min(h, int(np.ceil(y1)))
    if ix1 - ix0 < 8 or iy1 - iy0 < 8:
        raise ValueError(f"box {box!r} is smaller than 8x8 px inside the frame; nothing to measure")
    return ix0, iy0, ix1, iy1


def _angle(frm, to) -> float:
    return float(np.degrees(np.arctan2(to[1] - frm[1], to[0] - frm[0])) % 360.0)


def paper_heading(frame: np.ndarray, box, *, bilateral_d: int = 5, sigma_color: float = 50.0,
                  sigma_space: float = 5.0, ref_rank: int = 4, colour_tol: float = 60.0,
                  scan_pick: str = "first", keep_stages: bool = False) -> HeadingResult:
    """The paper's Figure 21 algorithm on the detector ``box`` (x0, y0, x1, y1) px of ``frame``.

    ``ref_rank`` = 4 is the 5th of the nine sorted values (the median), ``colour_tol`` the largest
    per-channel |pixel - reference| that still counts as "red", ``scan_pick`` "first" takes the first
    red pixel met in scan order on the first red row/column, "middle" the middle of that run.
    """
    check_frame(frame, shape=None, content=False)
    if scan_pick not in ("first", "middle"):
        raise ValueError(f"scan_pick must be 'first' or 'middle', got {scan_pick!r}")
    x0, y0, x1, y1 = _check_box(box, frame)
    stages: dict[str, np.ndarray] = {}
    crop = frame[y0:y1, x0:x1]                                            # Stage-2
    filt = cv2.bilateralFilter(np.ascontiguousarray(crop), bilateral_d, sigma_color, sigma_space)  # Stage-3
    h, w = filt.shape[:2]
    cy, cx = h // 2, w // 2
    nine = filt[cy - 1:cy + 2, cx - 1:cx + 2].reshape(-1, 3)              # Stage-4
    ref = np.sort(nine, axis=0)[ref_rank].astype(np.int16)
    close = np.max(np.abs(filt.astype(np.int16) - ref), axis=2) <= colour_tol
    if keep_stages:
        two = np.full_like(filt, 255)
        two[close] = (0, 0, 255)
        stages.update(crop=crop.copy(), bilateral=filt, two_colour=two)
    if close.sum() < 10:
        return HeadingResult(None, "paper", "too few pixels near the reference colour", stages=stages)
    rows, cols = np.nonzero(close.any(axis=1))[0], np.nonzero(close.any(axis=0))[0]

    def pick(idx):
        idx = np.nonzero(idx)[0]
        return float(idx[0]) if scan_pick == "first" else float(idx[[0, -1]].mean())

    pts = np.array([                                                      # Stage-5: right, left, bottom, top
        [cols[-1], pick(close[:, cols[-1]])],
        [cols[0], pick(close[:, cols[0]])],
        [pick(close[rows[-1], :]), rows[-1]],
        [pick(close[rows[0], :]), rows[0]],
    ], dtype=float)
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2)                  # Stage-6
    iu = np.triu_indices(4, 1)
    k = int(np.argmin(d[iu]))
    a, b = iu[0][k], iu[1][k]
    others = [i for i in range(4) if i not in (a, b)]
    keep = a if d[a, others].sum() >= d[b, others].sum() else b
    corners = pts[sorted(others + [keep])]
    sides = [np.linalg.norm(corners[i] - corners[(i + 1) % 3]) for i in range(3)]   # Stage-7
    s = int(np.argmin(sides))                                             # side (s, s+1) is the base
    apex, base_mid = corners[(s + 2) % 3], (corners[s] + corners[(s + 1) % 3]) / 2
    if np.allclose(apex, base_mid):
        return HeadingResult(None, "paper", "degenerate triangle (all corners coincide)", stages=stages)
    off = np.array([x0, y0], float)
    if keep_stages:
        vis = filt.copy()
        for p in pts:
            cv2.circle(vis, (int(p[0]), int(p[1])), 2, (255, 0, 0), -1)
        stages["scan_points"] = vis
        tri = filt.copy()
        cv2.polylines(tri, [corners.astype(np.int32)], True, (0, 255, 0), 1)
        cv2.line(tri, tuple(base_mid.astype(int)), tuple(apex.astype(int)), (255, 0, 0), 1)
        stages["triangle"] = tri
    return HeadingResult(_angle(base_mid, apex), "paper", "", tuple(apex + off), tuple(base_mid + off),
                         [tuple(c + off) for c in corners], stages)


def robust_heading(frame: np.ndarray, box, *, margin: float = 0.15, region: float = 0.55,
                   min_area_frac: float = 0.25, plate_tol: float = 0.25, plate_probe: float = 0.375,
                   keep_stages: bool = False, center=None,
                   check: TriangleCheck | None = RIG_TRIANGLE_CHECK, merge_pieces: bool = True,
                   plate_hull: bool = True, fit: EdgeFit | None = RIG_EDGE_FIT) -> HeadingResult:
    """Heading that tolerates a shifted or wrongly sized box, colour casts and floors of any colour.

    The crop is the box grown by ``margin`` of its side; the disc region searched is a circle of
    ``region`` x box side around the box centre, narrowed to the plate (pixels within ``plate_tol``
    of the plate's white-balanced colour, holes filled; the plate's colour is the median within
    ``plate_probe`` x box side of the box centre); blobs smaller than ``min_area_frac`` of the
    expected triangle area are ignored.

    ``check`` (default: the rig's :class:`TriangleCheck`; None: no shape check, nothing refused) refuses
    a heading whose blob does not look like the rig's triangle on the plate: the result then has no
    heading and ``reason`` starts with "refused: ". ``center``: the plate centre in px (the
    detector's centre; default the box centre), which the triangle must agree with. ``merge_pieces``
    (with a check): a triangle split into pieces (a cable across it) is measured as the convex hull
    of its pieces, which must then pass every check (``checks["values"]["merged"]`` says how many).
    ``plate_hull``: the plate is the convex hull of its largest plate-coloured part and the parts of at
    least 2 % of its area (else the largest part with its holes filled, which loses a triangle an
    occluder has cut open and the pieces in the other parts).
    ``fit`` (with a check; default the rig's :class:`EdgeFit`, None: the moments alone, as before): a
    cut triangle, one whose moments and outline disagree, or one the shape checks refuse is measured
    by fitting the rig's triangle to its seen edges (``checks["values"]["fit"]`` is 1 then).
    """
    check_frame(frame, shape=None, content=False)
    _check_box(box, frame)
    bx0, by0, bx1, by1 = (float(v) for v in box)
    # with the detector's centre, a box clipped at the border still measures the robot by its larger side
    side = 0.5 * ((bx1 - bx0) + (by1 - by0)) if center is None else max(bx1 - bx0, by1 - by0)
    m = margin * side
    x0, y0, x1, y1 = _check_box((bx0 - m, by0 - m, bx1 + m, by1 + m), frame)
    crop = frame[y0:y1, x0:x1].astype(np.float32)
    h, w = crop.shape[:2]
    c = np.array([(bx0 + bx1) / 2 - x0, (by0 + by1) / 2 - y0]) if center is None else \
        np.asarray(center, float) - (x0, y0)
    yy, xx = np.mgrid[0:h, 0:w]
    disc = (xx - c[0]) ** 2 + (yy - c[1]) ** 2 <= (region * side) ** 2
    if disc.sum() < 50:
        return HeadingResult(None, "robust", "box lies mostly outside the frame")
    # White balance on the plate: the median colour near the box centre, where the plate is the
    # majority even with the triangle inside and the box shifted by a fifth of the robot.
    probe = (xx - c[0]) ** 2 + (yy - c[1]) ** 2 <= (plate_probe * side) ** 2
    plate = np.median(crop[probe], axis=0) + 1.0
    wb = crop / plate
    # The plate itself: plate-coloured pixels, the largest such blob, its holes (the triangle) filled.
    # Searching inside it keeps a floor of the triangle's colour out, even all around the robot.
    plate_like = ((np.abs(wb - 1.0).max(axis=2) < plate_tol) & disc).astype(np.uint8)
    plate_seen = plate_like.astype(bool)            # before the closing: where plate truly shows (the edge fit)
    # closing bridges the narrow plate strip between the apex and the rim where noise or JPEG break it
    plate_like = cv2.morphologyEx(plate_like, cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))
    n, lab, st, _ = cv2.connectedComponentsWithStats(plate_like, connectivity=4)
    if n > 1:
        big = 1 + int(np.argmax(st[1:, cv2.CC_STAT_AREA]))
        filled = np.zeros_like(plate_like)
        parts = [i for i in range(1, n) if i == big or st[i, cv2.CC_STAT_AREA] >= 0.02 * np.pi * (side / 2) ** 2]
        if plate_hull:
            # the plate is convex: its hull also covers a triangle an occluder has cut open to the rim,
            # and the parts an occluder across the robot has cut it into
            pts_p = np.column_stack(np.nonzero(np.isin(lab, parts))[::-1]).astype(np.int32)
            cv2.fillConvexPoly(filled, cv2.convexHull(pts_p), 1)
        else:
            contours, _ = cv2.findContours((lab == big).astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
            cv2.drawContours(filled, contours, -1, 1, -1)
        inside = filled.astype(bool) & disc
        if inside.sum() >= 0.5 * np.pi * (side / 2) ** 2 * 0.8:            # most of the plate was found
            disc = inside
    red = wb[..., 2] - 0.5 * (wb[..., 0] + wb[..., 1])
    plate_region = disc
    lo, hi = np.percentile(red[disc], [1, 99.5])
    if hi - lo < 0.1:
        return HeadingResult(None, "robust", "no coloured triangle on the plate (flat colour)")
    u8 = np.clip((red - lo) / (hi - lo) * 255, 0, 255).astype(np.uint8)
    thr, _ = cv2.threshold(u8[disc], 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    mask = ((u8 > thr) & disc).astype(np.uint8)
    n, lab, st, cen = cv2.connectedComponentsWithStats(mask, connectivity=8)
    expected = RIG.triangle_area_r2 * (side / 2) ** 2                     # triangle area, R = side / 2
    best, best_d = 0, np.inf
    for i in range(1, n):
        if st[i, cv2.CC_STAT_AREA] < min_area_frac * expected:
            continue
        dist = np.hypot(*(cen[i] - c))
        if dist < best_d:
            best, best_d = i, dist
    if best == 0:
        return HeadingResult(None, "robust", "no blob of triangle size near the box centre")
    blob = lab == best
    merged = 0
    pieces_mask = blob
    if merge_pieces and check is not None:
        # a thin occluder (a cable) splits the triangle: the convex hull of the pieces near the plate
        # centre is the triangle again when the cut left its corners; the shape checks then judge it
        pc0 = (np.asarray(center, float) - (x0, y0)) if center is not None else c
        pieces = [i for i in range(1, n) if st[i, cv2.CC_STAT_AREA] >= check.fragment_frac * expected
                  and np.hypot(*(cen[i] - pc0)) <= check.fragment_radius * side / 2]
        if best in pieces and len(pieces) > 1:
            pts_u = np.column_stack(np.nonzero(np.isin(lab, pieces))[::-1]).astype(np.int32)
            hull = np.zeros(blob.shape, np.uint8)
            cv2.fillConvexPoly(hull, cv2.convexHull(pts_u), 1)
            pieces_mask = np.isin(lab, pieces)
            blob, merged = hull.astype(bool), len(pieces)
    area = int(blob.sum())
    if area > 3.0 * expected:
        return HeadingResult(None, "robust", f"red blob of {area} px is too large for the robot's triangle")
    pc_fit = (np.asarray(center, float) - (x0, y0)) if center is not None else c

    def edge_fit() -> HeadingResult:
        assert check is not None and fit is not None
        # other red pieces of a split triangle that are not measured with it (merge_pieces False)
        measured = set(np.unique(lab[pieces_mask]).tolist())
        frags = sum(1 for i in range(1, n) if i not in measured and st[i, cv2.CC_STAT_AREA] >= check.fragment_frac * expected
                    and np.hypot(*(cen[i] - pc_fit)) <= check.fragment_radius * side / 2)
        return _edge_fit_heading(frame, (x0, y0, x1, y1), pieces_mask, plate_seen, cut, pc_fit,
                                 max(bx1 - bx0, by1 - by0) / 2, check, fit, merged, frags, keep_stages, plate_region, u8)
    if check is not None and fit is not None:
        cut = _cut_edge(pieces_mask, plate_seen, fit)
        if merged or cut[0].sum() >= fit.cut_min_px:
            return edge_fit()
    # Soft weights on the blob's rim reduce pixel quantisation (anti-aliased, blurred edges).
    grown = cv2.dilate(blob.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    around = disc & ~grown
    if not around.any():
        return HeadingResult(None, "robust", "no plate around the red blob (the disc is all blob)")
    cls_lo, cls_hi = np.median(u8[around]), np.median(u8[blob])
    wgt = np.clip((u8.astype(np.float32) - cls_lo) / max(cls_hi - cls_lo, 1.0), 0, 1) * grown
    if merged:
        wgt = blob.astype(np.float32)               # the occluded strip counts as triangle
    W = wgt.sum()
    mx, my = (wgt * xx).sum() / W, (wgt * yy).sum() / W
    dx, dy = xx - mx, yy - my
    mu20, mu02, mu11 = (wgt * dx * dx).sum() / W, (wgt * dy * dy).sum() / W, (wgt * dx * dy).sum() / W
    theta = 0.5 * np.arctan2(2 * mu11, mu20 - mu02)                       # long principal axis
    ax = np.array([np.cos(theta), np.sin(theta)])
    proj = dx * ax[0] + dy * ax[1]
    if (wgt * proj ** 3).sum() < 0:                                       # tail of the projection = apex
        theta += np.pi
        ax = -ax
    heading = float(np.degrees(theta) % 360.0)
    if not np.isfinite(heading):
        return HeadingResult(None, "robust", "the blob's moments are not finite")
    off = np.array([x0, y0], float)
    corners = []
    tri_area = 0.0
    pts = np.column_stack(np.nonzero(blob)[::-1]).astype(np.float32).reshape(-1, 1, 2)
    try:
        tri_area, tri = cv2.minEnclosingTriangle(pts)
        if tri is None:         # OpenCV finds no triangle for some degenerate blobs: checked as "no triangle"
            tri_area = 0.0
        else:
            corners = [tuple(p + off) for p in tri.reshape(-1, 2)]
    except cv2.error:
        pass
    confidence: float | None = None
    checks: dict = {}
    why = ""
    if check is not None:
        r_plate = max(bx1 - bx0, by1 - by0) / 2
        pc = (np.asarray(center, float) - off) if center is not None else c
        others = [(float(st[i, cv2.CC_STAT_AREA]), cen[i]) for i in range(1, n)
                  if i != best and not (merged and np.hypot(*(cen[i] - pc)) <= check.fragment_radius * r_plate)]
        confidence, checks, why = check_triangle(check, area, float(tri_area), [np.array(p) - off for p in corners],
                                                 heading, np.array([mx, my]), pc, r_plate, others)
    reach = float(proj[blob].max())
    apex = np.array([mx, my]) + ax * reach
    base_mid = np.array([mx, my]) - ax * reach / 2                        # centroid is 1/3 up from the base
    stages = {}
    if keep_stages:
        stages["crop"] = frame[y0:y1, x0:x1].copy()
        stages["plate"] = (plate_region * 255).astype(np.uint8)
        stages["redness"] = u8
        stages["mask"] = (blob * 255).astype(np.uint8)
        vis = frame[y0:y1, x0:x1].copy()
        if corners:
            cv2.polylines(vis, [np.array([np.array(p) - off for p in corners], np.int32)], True, (0, 255, 0), 1)
        cv2.line(vis, tuple(base_mid.astype(int)), tuple(apex.astype(int)), (255, 0, 0), 1)
        stages["fitted"] = vis
    if checks:
        checks["values"]["merged"] = float(merged)
    if not why and check is not None and fit is not None and checks["values"].get("axis_disagree_deg", 0.0) > fit.outline_disagree_deg:
        # the outline and the redness moments disagree: the inside is not evenly red (a highlight, a
        # shadow, a plate-coloured occluder); the outline is what the triangle's shape fixes
        return edge_fit()
    if why and check is not None and fit is not None and fit.refit_refused:
        # the blob is not the rig's triangle as a whole: perhaps a cut that left no trace next to it
        # (an occluder of the plate's colour); its seen edges may still fit the rig's triangle
        refit = edge_fit()
        if refit.found:
            return refit
    if why:
        return HeadingResult(None, "robust", REFUSED + why, tuple(apex + off), tuple(base_mid + off), corners, stages,
                             None, checks, heading)
    return HeadingResult(heading, "robust", "", tuple(apex + off), tuple(base_mid + off), corners, stages,
                         confidence, checks)


def _margin(value: float, lo: float, hi: float) -> float:
    """1 at the middle of [lo, hi], 0 at its ends, negative outside."""
    mid, half = (lo + hi) / 2, (hi - lo) / 2
    return 1.0 - abs(value - mid) / half


def check_triangle(ck: TriangleCheck, area: float, tri_area: float, corners: list, heading: float, centroid,
                   plate_centre, r_plate: float, others: list) -> tuple[float, dict, str]:
    """The shape checks of :class:`TriangleCheck` on a measured blob (crop px): (confidence, the
    measured values, the first failed check's reason or "")."""
    expected = RIG.triangle_area_r2 * r_plate ** 2
    vals: dict[str, float] = {"area_ratio": area / expected if expected > 0 else float("inf"),
                              "fill": area / tri_area if tri_area > 0 else 0.0}
    margins = {"area_ratio": _margin(vals["area_ratio"], *ck.area_range),
               "fill": (vals["fill"] - ck.fill_min) / (1.0 - ck.fill_min)}
    if len(corners) == 3:
        p = [np.asarray(q, float) for q in corners]
        sides = [float(np.linalg.norm(p[(i + 1) % 3] - p[(i + 2) % 3])) for i in range(3)]   # side i faces corner i
        order = np.argsort(sides)
        base, leg1, leg2 = (sides[k] for k in order)
        apex = p[int(order[0])]
        b0, b1 = (p[int(k)] for k in order[1:])
        v0, v1 = b0 - apex, b1 - apex
        ang = float(np.degrees(np.arccos(np.clip(v0 @ v1 / (np.linalg.norm(v0) * np.linalg.norm(v1) + 1e-9), -1, 1))))
        tri_heading = float(np.degrees(np.arctan2(*(apex - (b0 + b1) / 2)[::-1])) % 360)
        vals.update(leg_ratio=leg1 / leg2 if leg2 > 0 else 0.0, base_ratio=base / leg2 if leg2 > 0 else 0.0,
                    apex_angle_deg=ang, axis_disagree_deg=angle_error(tri_heading, heading),
                    apex_radius=float(np.linalg.norm(apex - plate_centre)) / r_plate)
        margins.update(leg_ratio=(vals["leg_ratio"] - ck.leg_ratio_min) / (1.0 - ck.leg_ratio_min),
                       base_ratio=_margin(vals["base_ratio"], *ck.base_ratio_range),
                       apex_angle_deg=_margin(ang, *ck.apex_angle_range_deg),
                       axis_disagree_deg=1.0 - vals["axis_disagree_deg"] / ck.axis_agree_deg,
                       apex_radius=_margin(vals["apex_radius"], *ck.apex_radius_range))
    else:
        margins["triangle_fit"] = -1.0
    vals["centre_offset"] = float(np.linalg.norm(np.asarray(centroid) - plate_centre)) / r_plate
    margins["centre_offset"] = 1.0 - vals["centre_offset"] / ck.centre_offset_max
    pieces = [a for a, q in others if a >= ck.fragment_frac * expected
              and np.linalg.norm(np.asarray(q) - plate_centre) <= ck.fragment_radius * r_plate]
    vals["fragments"] = float(len(pieces))
    margins["fragments"] = 1.0 if not pieces else -1.0
    names = {"area_ratio": "blob area {v:.2f} x the rig triangle's", "fill": "blob fills {v:.2f} of its triangle",
             "leg_ratio": "legs unequal (ratio {v:.2f})", "base_ratio": "base / leg {v:.2f} unlike the rig's 0.63",
             "apex_angle_deg": "apex angle {v:.0f} deg unlike the rig's 37",
             "axis_disagree_deg": "triangle axis and moments disagree by {v:.0f} deg",
             "apex_radius": "apex {v:.2f} R from the plate centre (rig: 0.85)",
             "centre_offset": "triangle {v:.2f} R off the plate centre", "fragments": "triangle split ({v:.0f} more pieces)",
             "triangle_fit": "no triangle fits the blob{v}"}
    failed = [k for k, m in margins.items() if not m >= 0]            # a NaN (nothing measurable) fails too
    why = "; ".join(names[k].format(v=vals.get(k, "")) for k in failed)
    conf = 0.0 if failed else float(np.clip(min(margins.values()), 0.0, 1.0))
    return conf, {"values": vals, "margins": margins}, why


METHODS: dict[str, Callable[..., HeadingResult]] = {"paper": paper_heading, "robust": robust_heading}


def wrap_deg(angle: float) -> float:
    """An angle in degrees wrapped to [-180, 180): the signed turn it stands for."""
    return float((angle + 180.0) % 360.0 - 180.0)


def angle_error(a: float, b: float) -> float:
    """Smallest absolute difference of two headings in degrees, in [0, 180]."""
    return abs(wrap_deg(a - b))


@dataclass
class DirectionCorrection:
    """Figure 22: where the robot points and the turn that aligns it with the grid."""
    heading: float              # measured heading, degrees
    region: int                 # quadrant of Figure 22: heading in [90 r, 90 (r + 1))
    direction: int              # nearest grid direction, minigrid index (0 right, 1 down, 2 left, 3 up)
    direction_heading: float    # that direction in degrees (90 x direction)
    turn_deg: float             # signed turn, + = clockwise in the image = to the right, in [-45, 45)
    turn: str                   # "right", "left" or "none"
    n_turn_steps: int           # the turn in the robot's turning steps (3 degrees in Table 3)


def direction_correction(heading: float, step_deg: float = 3.0) -> DirectionCorrection:
    """The nearest grid direction to ``heading`` and the turn to reach it (none if under half a step)."""
    if heading is None or not np.isfinite(heading):
        raise ValueError(f"heading must be a finite angle in degrees, got {heading!r}")
    hd = float(heading) % 360.0
    direction = int(np.floor((hd + 45.0) / 90.0)) % 4
    turn = wrap_deg(direction * 90.0 - hd)
    steps = int(round(turn / step_deg)) if step_deg > 0 else 0
    side = "none" if steps == 0 else ("right" if turn > 0 else "left")
    return DirectionCorrection(hd, int(hd // 90.0) % 4, direction, direction * 90.0, float(turn), side, abs(steps))
