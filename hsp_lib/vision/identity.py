"""A robot's identity on its plate: a colour code the top-view camera reads, refused rather than guessed.

Each plate carries four small dots beside the heading triangle, two on each side
(:class:`PlateCode`, positions in the robot's frame: u forward, v right, in units of the plate
radius R). Each dot has one of three colours (black, blue, green); the four colours are one code
word. Only words whose colour indices sum to a multiple of 3 are identities (a single-parity code
over three symbols): any one misread dot gives a word that is no identity, so one error is always
detected and never turned into another robot's identity (:func:`read_identity` decodes only exact
words; it corrects nothing). The 27 such words are the identities 1..27 (:meth:`PlateCode.word`).

Reading needs the plate centre and the heading (:mod:`hsp_lib.vision.heading`): the dots are sampled
where the code puts them at that pose. Each dot's colour is judged against the plate's own colour
next to it (the ratio per channel, which cancels the room's gain and colour cast and a shadow's
darkening), as the nearest of the palette's colours with a margin; a dot nearer no colour, or two
colours alike, is "unread" and so is the identity. A wrong heading (a flip, a turn of more than a
dot's radius at the dots' distance) samples plate or triangle where the dots should be, which reads
as no colour: refused.

The dots sit where the heading code does not look for its triangle: at least 0.2 R from the
triangle's edges (the edge fit's "plate just beyond the edge" stays plate) and 0.1 R inside the
white plate (the plate's outline stays whole). Their colours have no red (the heading code's
triangle is the plate's red), so the triangle's threshold is unchanged.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import cv2
import numpy as np

from .frames import check_frame
from .rig import RIG

BLACK, BLUE, GREEN = 0, 1, 2


@dataclass(frozen=True)
class PlateCode:
    """The colour code on every robot's plate: where the dots are, how big, which colours."""

    dots_uv: tuple[tuple[float, float], ...] = ((0.42, -0.52), (-0.05, -0.68), (0.42, 0.52), (-0.05, 0.68))
    """Dot centres in units of the plate radius R, robot frame (u forward, v right): left front,
    left rear, right front, right rear. The order is the code word's order. The layout turned by 180
    degrees lies 0.4 R from every dot (far beyond :func:`locate_dots`' search), so a flipped heading
    finds no dots instead of reading the word backwards (another identity)."""
    dot_radius: float = 0.14
    """Dot radius in R (2.2 cm dots on the rig's 16 cm plate: 8.5 px across in the 800x600 frame)."""
    colours_bgr: tuple[tuple[float, float, float], ...] = ((35.0, 35.0, 35.0), (185.0, 75.0, 25.0), (60.0, 185.0, 40.0))
    """The printed colours (BGR, as the renderer draws them on a 235-grey plate): black, blue, green."""
    names: tuple[str, ...] = ("black", "blue", "green")
    """The colours' names, in :attr:`colours_bgr`'s order."""
    plate_bgr: tuple[float, float, float] = (235.0, 235.0, 235.0)
    """The plate colour the printed colours are measured against (their ratios are the references)."""
    sample_radius: float = 0.07
    """Radius in R of the disc sampled at each dot's centre (half the dot: a heading or centre error
    of up to half the dot's radius still samples the dot alone)."""
    ring: tuple[float, float] = (0.28, 0.43)
    """Inner and outer radius in R, around where the code puts each dot: a dot is looked for within the
    inner one (its radius and half its radius again: a detector's centre a few px off), and the plate
    pixels between the two are its reference colour."""
    brightness_slack: float = 2.0
    """A coloured dot's brightness (its largest ratio to the plate) may differ from its colour's by this
    factor either way at no cost (clipping, a highlight's edge, JPEG) (:func:`colour_distances`)."""
    dark_slack: float = 3.0
    """A dark colour's dot may be up to this many times brighter than the colour (bloom, a highlight's
    edge, blur bring light into it; nothing makes it darker than black)."""
    plate_min: float = 0.8
    """A disc at least this bright (its largest ratio to the plate beside it) may be plate (no dot)."""
    brightness_weight: float = 1.0
    """Weight of the brightness's log difference beyond the slack against the chromaticity's distance."""
    max_dist: float = 0.2
    """Largest distance (:func:`colour_distances`) from a colour at which a dot is read as that colour."""
    min_ratio: float = 2.0
    """Every other code colour must be at least this many times farther than the nearest (a dot
    between two colours could be read as the wrong one)."""
    plate_ratio: float = 1.2
    """The plate (no dot) must be at least this many times farther than the nearest colour (a faded
    dot is still its colour; reading it as plate only refuses)."""
    max_spread: float = 0.22
    """Largest spread (the per-channel inter-quartile range of the ratios, max over channels) of the
    sampled disc: more means the disc is not one colour (an edge, an occluder, a highlight)."""

    def __post_init__(self):
        if len(self.dots_uv) < 2 or any(len(p) != 2 for p in self.dots_uv):
            raise ValueError(f"PlateCode.dots_uv must be two or more (u, v) pairs, got {self.dots_uv!r}")
        if len(self.colours_bgr) < 2 or len(self.colours_bgr) != len(self.names):
            raise ValueError(f"PlateCode.colours_bgr needs two or more colours, one name each; got "
                             f"{len(self.colours_bgr)} colours and {len(self.names)} names")
        if not 0 < self.sample_radius < self.dot_radius < 0.5:
            raise ValueError(f"PlateCode: need 0 < sample_radius < dot_radius < 0.5 (R), got "
                             f"{self.sample_radius!r}, {self.dot_radius!r}")
        if not 0 < self.ring[0] < self.ring[1]:
            raise ValueError(f"PlateCode.ring must be (inner, outer) radii with 0 < inner < outer, got {self.ring!r}")
        for k in ("max_dist", "max_spread"):
            if not getattr(self, k) > 0:
                raise ValueError(f"PlateCode.{k} must be positive, got {getattr(self, k)!r}")
        for k in ("min_ratio", "plate_ratio"):
            if not getattr(self, k) >= 1:
                raise ValueError(f"PlateCode.{k} must be at least 1, got {getattr(self, k)!r}")

    @property
    def n_symbols(self) -> int:
        return len(self.colours_bgr)

    @property
    def words(self) -> tuple[tuple[int, ...], ...]:
        """Every identity's word, identity k at index k - 1: the words whose symbols sum to a multiple
        of the number of colours, in lexicographic order."""
        return _words(len(self.dots_uv), self.n_symbols)

    @property
    def identities(self) -> range:
        """The identities a plate can carry: 1 .. number of words."""
        return range(1, len(self.words) + 1)

    def word(self, identity: int) -> tuple[int, ...]:
        """The code word (a colour index per dot) of ``identity``; ValueError for no such identity."""
        if isinstance(identity, bool) or not isinstance(identity, (int, np.integer)) or identity not in self.identities:
            raise ValueError(f"plate identity must be an integer in 1..{len(self.words)}, got {identity!r}")
        return self.words[int(identity) - 1]

    def identity(self, word) -> int | None:
        """The identity of an exactly read ``word``, or None when it is no identity's word."""
        try:
            return self.words.index(tuple(int(s) for s in word)) + 1
        except ValueError:
            return None

    def references(self) -> np.ndarray:
        """Each colour's ratio to the plate, per channel (n_colours, 3): what a dot reads as."""
        return np.asarray(self.colours_bgr, float) / np.asarray(self.plate_bgr, float)

    def dot_centres(self, center_px, heading_deg: float, radius_px: float) -> np.ndarray:
        """The dots' centres in px (n_dots, 2) of a plate at ``center_px`` facing ``heading_deg``."""
        t = np.deg2rad(float(heading_deg))
        u, v = np.array([np.cos(t), np.sin(t)]), np.array([-np.sin(t), np.cos(t)])
        uv = np.asarray(self.dots_uv, float)
        return np.asarray(center_px, float) + radius_px * (uv[:, :1] * u + uv[:, 1:] * v)


def _words(n_dots: int, n_symbols: int) -> tuple[tuple[int, ...], ...]:
    return tuple(w for w in itertools.product(range(n_symbols), repeat=n_dots) if sum(w) % n_symbols == 0)


PLATE_CODE = PlateCode()
"""The kit's plate code: four dots, three colours, 27 identities."""

SS = 8   # supersampling of the dots (exact sub-pixel discs, area-averaged edges), as the renderer's robot


def draw_code(img: np.ndarray, center_px, heading_deg: float, radius_px: float, identity: int,
              code: PlateCode = PLATE_CODE, plate_bgr=None) -> None:
    """Draw ``identity``'s dots in place on a float32 BGR image, onto a plate (radius ``radius_px``)
    at ``center_px`` facing ``heading_deg``. ``plate_bgr``: the plate's colour as drawn (a jittered
    plate's colours are scaled with it, as a print under that light); None: :attr:`PlateCode.plate_bgr`."""
    word = code.word(identity)
    tint = np.ones(3) if plate_bgr is None else np.asarray(plate_bgr, float) / np.asarray(code.plate_bgr, float)
    H, W = img.shape[:2]
    r = code.dot_radius * radius_px
    for (x, y), s in zip(code.dot_centres(center_px, heading_deg, radius_px), word):
        x0, y0 = int(np.floor(x - r)) - 2, int(np.floor(y - r)) - 2
        x1, y1 = int(np.ceil(x + r)) + 3, int(np.ceil(y + r)) + 3
        cx0, cy0, cx1, cy1 = max(x0, 0), max(y0, 0), min(x1, W), min(y1, H)
        if cx1 <= cx0 or cy1 <= cy0:
            continue
        canvas = np.zeros(((y1 - y0) * SS, (x1 - x0) * SS), np.uint8)
        fx, fy = (x - x0 + 0.5) * SS - 0.5, (y - y0 + 0.5) * SS - 0.5
        cv2.circle(canvas, (int(round(fx * 16)), int(round(fy * 16))), int(round(r * SS * 16)), 255, -1, cv2.LINE_8, shift=4)
        cover = cv2.resize(canvas, (x1 - x0, y1 - y0), interpolation=cv2.INTER_AREA).astype(np.float32)[..., None] / 255
        cover = cover[cy0 - y0:cy1 - y0, cx0 - x0:cx1 - x0]
        colour = np.clip(np.asarray(code.colours_bgr[s], float) * tint, 0, 255).astype(np.float32)
        img[cy0:cy1, cx0:cx1] = img[cy0:cy1, cx0:cx1] * (1 - cover) + colour * cover


@dataclass
class IdentityReading:
    """What :func:`read_identity` read on one plate."""

    identity: int | None
    """The identity (1..), or None when the code was not read or is no identity's word."""
    symbols: tuple = ()
    """Per dot, the colour index read, or None where the dot was unread."""
    reason: str = ""
    """Why ``identity`` is None ("" when read)."""
    dots: list = field(default_factory=list)
    """Per dot: its centre (px), the ratio read (per channel), distances to each colour, spread."""

    @property
    def read(self) -> bool:
        return self.identity is not None


def read_identity(frame: np.ndarray, center_px, heading_deg: float, radius_px: float,
                  code: PlateCode = PLATE_CODE) -> IdentityReading:
    """Read the code on the plate at ``center_px`` (px), facing ``heading_deg`` (degrees, the heading
    convention of :mod:`hsp_lib.vision.heading`), of radius ``radius_px``.

    The dots are first found near where the code puts them (:func:`locate_dots`: a detector's centre
    is a few px off), then each dot's colour is read from the disc at its centre against the plate in
    the ring around it, then the word's identity.

    Never guesses: a dot out of the frame, not found, not one colour, or nearer no palette colour (or
    two alike) is unread and leaves the identity None; so does a read word that is no identity's (a
    misread dot). Bad input raises ``ValueError`` naming it."""
    check_frame(frame, shape=None, content=False)
    c = np.asarray(center_px, float)
    if c.shape != (2,) or not np.all(np.isfinite(c)):
        raise ValueError(f"plate centre must be (x, y) px, finite, got {center_px!r}")
    if heading_deg is None or not np.isfinite(heading_deg):
        raise ValueError(f"heading must be a finite angle in degrees, got {heading_deg!r}")
    if isinstance(radius_px, bool) or not isinstance(radius_px, (int, float, np.floating)) or not radius_px > 2 \
            or not np.isfinite(radius_px):
        raise ValueError(f"plate radius must be a number of px above 2, got {radius_px!r}")
    H, W = frame.shape[:2]
    reach = code.ring[1] * radius_px + 2
    centres = code.dot_centres(c, heading_deg, radius_px)
    if np.any(centres - reach < 0) or np.any(centres[:, 0] + reach >= W) or np.any(centres[:, 1] + reach >= H):
        out = [k + 1 for k, p in enumerate(centres) if p[0] - reach < 0 or p[1] - reach < 0 or p[0] + reach >= W
               or p[1] + reach >= H]
        return IdentityReading(None, (), f"code not read: dot{'s' if len(out) > 1 else ''} "
                               f"{', '.join(map(str, out))} at the frame's border", [])
    # everything below works on the plate's neighbourhood only (a crop, its own px)
    half = (float(np.max(np.hypot(*np.asarray(code.dots_uv, float).T))) + code.ring[1] + 0.15) * radius_px + 3
    ox, oy = max(int(np.floor(c[0] - half)), 0), max(int(np.floor(c[1] - half)), 0)
    img = frame[oy:min(int(np.ceil(c[1] + half)) + 1, H), ox:min(int(np.ceil(c[0] + half)) + 1, W)].astype(np.float32)
    off = np.array([ox, oy], float)
    c, found, refs = locate_dots(img, c - off, heading_deg, radius_px, code)
    symbols: list[int | None] = []
    dots: list[dict] = []
    why: list[str] = []
    rs = code.sample_radius * radius_px
    for k, (p, plate) in enumerate(zip(found, refs)):
        x0, y0 = max(int(np.floor(p[0] - rs)) - 1, 0), max(int(np.floor(p[1] - rs)) - 1, 0)
        x1, y1 = min(int(np.ceil(p[0] + rs)) + 2, img.shape[1]), min(int(np.ceil(p[1] + rs)) + 2, img.shape[0])
        crop = img[y0:y1, x0:x1]
        yy, xx = np.mgrid[y0:y1, x0:x1]
        inner = (xx - p[0]) ** 2 + (yy - p[1]) ** 2 <= rs ** 2 + 0.25
        if inner.sum() < 3 or not np.all(np.isfinite(plate)):
            symbols.append(None)
            dots.append({"center": tuple(p + off)})
            why.append(f"dot {k + 1}: too little plate around it to read")
            continue
        q = crop[inner] / plate
        ratio = np.median(q, axis=0)
        q25, q75 = np.percentile(q, [25, 75], axis=0)
        spread = float((q75 - q25).max())
        dist = colour_distances(ratio, code)
        order = np.argsort(dist)
        d1 = float(dist[order[0]])
        dots.append({"center": tuple(float(x) for x in p + off), "ratio": tuple(float(x) for x in ratio),
                     "dist": tuple(float(x) for x in dist), "spread": spread})
        names = code.names + ("plate",)
        if spread > code.max_spread:
            symbols.append(None)
            why.append(f"dot {k + 1} not one colour (spread {spread:.2f})")
        elif order[0] == code.n_symbols:
            symbols.append(None)
            why.append(f"dot {k + 1} reads as plate (no dot)")
        elif d1 > code.max_dist:
            symbols.append(None)
            why.append(f"dot {k + 1} near no code colour (ratio {ratio[0]:.2f}, {ratio[1]:.2f}, {ratio[2]:.2f})")
        elif min(dist[j] for j in range(code.n_symbols) if j != order[0]) < code.min_ratio * d1:
            symbols.append(None)
            other = min((j for j in range(code.n_symbols) if j != order[0]), key=lambda j: dist[j])
            why.append(f"dot {k + 1} between {names[order[0]]} and {names[other]}")
        elif dist[code.n_symbols] < code.plate_ratio * d1:
            symbols.append(None)
            why.append(f"dot {k + 1} between {names[order[0]]} and plate (faded)")
        else:
            symbols.append(int(order[0]))
    if why:
        return IdentityReading(None, tuple(symbols), "code not read: " + "; ".join(why), dots)
    ident = code.identity(symbols)
    if ident is None:
        read = "-".join(code.names[s] for s in symbols if s is not None)
        return IdentityReading(None, tuple(symbols), f"code {read} is no identity (a dot misread)", dots)
    return IdentityReading(ident, tuple(symbols), "", dots)


def colour_distances(ratio, code: PlateCode = PLATE_CODE) -> np.ndarray:
    """Distances of a dot's ratio to the plate (per channel, BGR) from each code colour and, last, from
    the plate itself (no dot). A colour is its chromaticity (the ratio over its sum: unchanged by a
    gain the plate shares, and by the plate's clipping in an over-exposed frame) and its brightness
    (the largest ratio), which costs nothing inside a window and its log distance beyond it: a
    factor :attr:`PlateCode.brightness_slack` either way of the colour's; for a dark colour (largest
    reference ratio under 0.3), up to :attr:`PlateCode.dark_slack` times its own and no chromaticity
    (mostly noise); for the plate, at least :attr:`PlateCode.plate_min`."""
    q = np.maximum(np.asarray(ratio, float), 1e-3)
    chroma = q / q.sum()
    m = float(q.max())
    out = []
    for ref in code.references():
        top = float(ref.max())
        dark = top < 0.3
        lo, hi = (0.0, top * code.dark_slack) if dark else (top / code.brightness_slack, top * code.brightness_slack)
        b = float(np.log(lo / m)) if m < lo else (float(np.log(m / hi)) if m > hi else 0.0)
        c = 0.0 if dark else float(np.linalg.norm(chroma - ref / ref.sum()))
        out.append(c + code.brightness_weight * b)
    plate_b = float(np.log(code.plate_min / m)) if m < code.plate_min else 0.0
    out.append(float(np.linalg.norm(chroma - 1 / 3)) + code.brightness_weight * plate_b)
    return np.array(out)


def _off_triangle(shape, c, heading_deg: float, radius_px: float, grow: float = 0.12) -> np.ndarray:
    """A mask of the frame without the heading triangle (grown by ``grow`` R) at this pose."""
    t = np.deg2rad(float(heading_deg))
    u, v = np.array([np.cos(t), np.sin(t)]), np.array([-np.sin(t), np.cos(t)])
    uv = np.asarray(RIG.triangle_uv, float)
    g = uv.mean(axis=0)
    d = uv - g
    uv = g + d * (1 + grow / np.linalg.norm(d, axis=1, keepdims=True))
    tri = np.asarray(c, float) + radius_px * (uv[:, :1] * u + uv[:, 1:] * v)
    keep = np.ones(shape, np.uint8)
    cv2.fillConvexPoly(keep, np.round(tri * 16).astype(np.int32), 0, cv2.LINE_8, shift=4)
    return keep.astype(bool)


def locate_dots(img: np.ndarray, center_px, heading_deg: float, radius_px: float, code: PlateCode = PLATE_CODE,
                iterations: int = 1, max_shift: float = 0.6) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(plate centre, dot centres, each dot's plate colour) refined from where the code puts the dots
    at this pose (a float32 BGR crop and its px): each dot is the centroid of the pixels unlike the
    plate within :attr:`PlateCode.ring`'s inner radius, off the triangle and on the plate, each
    pixel against the median of the ring's plate pixels (the dot's plate colour: a shadow's edge is
    not taken for a dot; NaN where the ring holds too little plate); the plate centre moves by the
    dots' median offset (``iterations`` times), then each dot found keeps its own centroid (the
    heading's small error) if that lies within ``max_shift`` dot radii of where the layout puts it;
    a dot not found there stays where the code puts it (it reads as no colour)."""
    c = np.asarray(center_px, float).copy()
    H, W = img.shape[:2]
    keep = _off_triangle((H, W), c, heading_deg, radius_px)
    r_dot, r_win, r_ref = code.dot_radius * radius_px, code.ring[0] * radius_px, code.ring[1] * radius_px
    gy, gx = np.mgrid[0:H, 0:W].astype(np.float32)
    found = code.dot_centres(c, heading_deg, radius_px)
    refs = np.full((len(found), 3), np.nan)
    for it in range(iterations + 1):
        pred = code.dot_centres(c, heading_deg, radius_px)
        got: list[np.ndarray | None] = []
        for k, p in enumerate(pred):
            x0, y0 = max(int(np.floor(p[0] - r_ref)), 0), max(int(np.floor(p[1] - r_ref)), 0)
            x1, y1 = min(int(np.ceil(p[0] + r_ref)) + 1, W), min(int(np.ceil(p[1] + r_ref)) + 1, H)
            yy, xx = gy[y0:y1, x0:x1], gx[y0:y1, x0:x1]
            d2 = (xx - p[0]) ** 2 + (yy - p[1]) ** 2
            ok = keep[y0:y1, x0:x1] & ((xx - c[0]) ** 2 + (yy - c[1]) ** 2 <= (0.88 * radius_px) ** 2)
            ring = ok & (d2 > r_win ** 2) & (d2 <= r_ref ** 2)
            for j, q in enumerate(pred):
                if j != k:
                    ring &= (xx - q[0]) ** 2 + (yy - q[1]) ** 2 > r_win ** 2
            if ring.sum() < 12:
                refs[k] = np.nan
                got.append(None)
                continue
            win = img[y0:y1, x0:x1]
            plate = np.median(win[ring], axis=0) + 1.0
            refs[k] = plate
            dev = np.abs(win / plate - 1.0).max(axis=2)
            w = np.clip((dev - 0.25) / 0.25, 0, 1) * (ok & (d2 <= r_win ** 2))
            if w.sum() >= 0.4 * np.pi * r_dot ** 2:
                got.append(np.array([(w * xx).sum(), (w * yy).sum()]) / w.sum())
            else:
                got.append(None)
        if it == iterations:
            # a dot keeps its own centroid only where the layout at this pose puts it (rigid plate)
            found = np.array([g if g is not None and np.hypot(*(g - p)) <= max_shift * r_dot else p
                              for g, p in zip(got, pred)])
            break
        offs = [g - p for g, p in zip(got, pred) if g is not None]
        if len(offs) < 2:
            found = pred
            break
        c = c + np.median(np.array(offs), axis=0)
    return c, found, refs
