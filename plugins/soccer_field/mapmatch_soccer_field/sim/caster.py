"""Objects into the frame: contact shadows, then a depth-tested ray caster.

Objects are drawn after the ground and the walls: soft shadows darken the ground around
their feet, opaque primitives are cast nearest-first by a depth test, and translucent nets
come last, over what they veil.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from mapmatch.geometry import Camera

from .rays import _RayGrid, _regions
from .shapes import _Group, _Prim


def _draw_objects(buf: np.ndarray, grid: _RayGrid, camera: Camera, groups: list[_Group],
                  x: float, y: float, heading: float, *, shadows: bool) -> None:
    """Shadows, then opaque parts nearest-first by depth test, then translucent nets."""
    if not groups:
        return
    R = camera.rotation(heading)
    C = np.array([x, y, camera.height_m])
    greg = _regions(grid, R, C, np.array([g.aabb for g in groups]))
    seen = [(g, r) for g, r in zip(groups, greg) if r is not None]
    if not seen:
        return
    if shadows:
        for g, _ in seen:
            if g.shadow is not None:
                _draw_shadow(buf, grid, R, C, g.shadow, heading)
    caster = _Caster(grid, buf, C, heading)
    jobs = [(p, reg) for g, _ in seen for p, reg in zip(g.prims, _regions(grid, R, C, g.boxes))
            if reg is not None]
    for p, reg in sorted(jobs, key=lambda j: j[0].alpha < 1):  # nets last, over what they veil
        caster.cast(p, reg)


class _Caster:
    """Ray-casts primitives into the sub-pixel buffers with a depth test.

    A primitive is cast once per output pixel (at one of its sub-pixels); pixels within
    one pixel of its silhouette are cast again at every sub-pixel. Interior pixels copy
    their sample to all their sub-pixels, which the final area downsample averages back.
    (A bar narrower than a pixel is still hit by most per-pixel samples, and each hit
    refines its neighbourhood, so thin goal-frame bars stay continuous.)
    """

    def __init__(self, grid: _RayGrid, buf: np.ndarray, C: np.ndarray, heading: float) -> None:
        self.grid, self.buf, self.C, self.ss = grid, buf, C, grid.ss
        self.cs, self.sn = math.cos(math.radians(heading)), math.sin(math.radians(heading))
        self.depth = grid.t_ground.copy()  # the ground hit is the first thing to beat
        self.buf32 = buf.view(np.uint32)[..., 0]
        self.flat = (buf.reshape(-1, 4), self.depth.reshape(-1), grid.ray0.reshape(-1, 3))

    def _rot(self, r: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World ray directions at this heading from heading-0 ones (..., 3)."""
        X, Y = r[..., 0], r[..., 1]
        return self.cs * X - self.sn * Y, self.sn * X + self.cs * Y, r[..., 2]

    def cast(self, p: _Prim, reg: tuple[slice, slice]) -> None:
        rr, cc = reg
        ss, o = self.ss, self.ss // 2
        if ss == 1:
            self._fine_box(p, rr, cc)
            return
        d = self._rot(self.grid.ray0[rr.start + o:rr.stop:ss, cc.start + o:cc.stop:ss])
        t = p.intersect(self.C, d)
        hit = np.isfinite(t)
        if not hit.any():
            return
        h, w = t.shape
        D = self.depth[rr, cc]
        B = self.buf32[rr, cc]  # one 32-bit word per BGRA sub-pixel: long 2-D inner loops
        if p.alpha < 1:  # an unlit translucent net: blend in place, edges do not matter
            near = _upsample(t, ss) < D
            veiled = cv2.convertScaleAbs(self.buf[rr, cc], alpha=1 - p.alpha,
                                         beta=p.alpha * float(np.mean(p.colour)))
            np.copyto(B, veiled.view(np.uint32)[..., 0], where=near)
            return
        u8, k3 = hit.view(np.uint8), np.ones((3, 3), np.uint8)
        inner = cv2.erode(u8, k3, borderType=cv2.BORDER_CONSTANT, borderValue=0).view(bool)
        edge = cv2.dilate(u8, k3).view(bool) & ~inner
        if inner.any():
            ri, ci = np.nonzero(inner)
            pts = self.C + t[ri, ci, None] * np.column_stack([a[ri, ci] for a in d])
            col = np.zeros((h, w, 4), np.uint8)
            col[ri, ci, :3] = np.clip(p.shade(pts) + 0.5, 0, 255).astype(np.uint8)
            col[..., 3] = 255
            tb = _upsample(np.where(inner, t, np.inf).astype(np.float32), ss)
            near = tb < D
            np.copyto(D, tb, where=near)
            np.copyto(B, _upsample(col, ss).view(np.uint32)[..., 0], where=near)
        if edge.any():
            ri, ci = np.nonzero(edge)
            sub = np.arange(ss)
            rows = (rr.start + ri * ss)[:, None, None] + sub[None, :, None]
            cols = (cc.start + ci * ss)[:, None, None] + sub[None, None, :]
            self._fine(p, (rows * self.grid.cols + cols).reshape(-1))

    def _fine_box(self, p: _Prim, rr: slice, cc: slice) -> None:
        """Cast at every sub-pixel of a screen box."""
        d = self._rot(self.grid.ray0[rr, cc])
        t = p.intersect(self.C, d)
        ri, ci = np.nonzero(t < self.depth[rr, cc])
        if len(ri):
            pts = self.C + t[ri, ci, None] * np.column_stack([a[ri, ci] for a in d])
            self._write(p, (ri + rr.start) * self.grid.cols + (ci + cc.start), t[ri, ci], pts)

    def _fine(self, p: _Prim, idx: np.ndarray) -> None:
        """Cast at the sub-pixels with flat indices ``idx``."""
        d = self._rot(self.flat[2][idx])
        t = p.intersect(self.C, d)
        ok = t < self.flat[1][idx]
        if ok.any():
            pts = self.C + t[ok, None] * np.column_stack([a[ok] for a in d])
            self._write(p, idx[ok], t[ok], pts)

    def _write(self, p: _Prim, idx: np.ndarray, t: np.ndarray, pts: np.ndarray) -> None:
        """Shade depth-tested hits at flat sub-pixels ``idx`` and write colour and depth."""
        colour, depth, _ = self.flat
        col = p.shade(pts)
        if p.alpha < 1:
            col = colour[idx, :3] * np.float32(1 - p.alpha) + col * np.float32(p.alpha)
        else:
            depth[idx] = t
        colour[idx, :3] = np.clip(col + 0.5, 0, 255).astype(np.uint8)


def _upsample(a: np.ndarray, ss: int) -> np.ndarray:
    """Each element of ``a`` (h, w[, c]) repeated over an ss × ss block."""
    return cv2.resize(a, (a.shape[1] * ss, a.shape[0] * ss), interpolation=cv2.INTER_NEAREST)


def _draw_shadow(buf: np.ndarray, grid: _RayGrid, R: np.ndarray, C: np.ndarray,
                 shadow: tuple[float, float, float, float], heading: float) -> None:
    """Darken the ground around an object's foot (soft contact shadow of overhead lights)."""
    sx, sy, rad, k = shadow
    c, s = math.cos(math.radians(heading)), math.sin(math.radians(heading))
    reg = _regions(grid, R, C, np.array([[[sx - rad, sy - rad, 0], [sx + rad, sy + rad, 0.001]]]))[0]
    if reg is None:
        return
    g = grid.g0[reg]
    ex = C[0] + c * g[..., 0] - s * g[..., 1] - sx
    ey = C[1] + s * g[..., 0] + c * g[..., 1] - sy
    f = 1 - k * np.exp(-(ex * ex + ey * ey) * (2.0 / rad ** 2))
    sub = buf[reg]
    sub[..., :3] = (sub[..., :3] * f[..., None]).astype(np.uint8)
