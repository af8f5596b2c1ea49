"""Minimal SVG charts for the validation report (no plotting dependency).

Two kinds: line charts (several series, optional markers) and heat maps (a
matrix on regular axes, e.g. an S-transform or rail displacement in space-time,
embedded as a small PNG written with zlib).
Each returns the SVG text; the report writes it next to ``docs/validation.md``.
"""

from __future__ import annotations

import base64
import struct
import zlib
from collections.abc import Sequence
from html import escape

import numpy as np

W, H = 640, 360  # px
M_LEFT, M_RIGHT, M_TOP, M_BOTTOM = 70, 20, 34, 48
COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#17becf")
# viridis anchors (matplotlib's colormap, 5 points), interpolated linearly
_VIRIDIS = np.array([[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]])


def _ticks(lo: float, hi: float, n: int = 5) -> list[float]:
    if hi <= lo:
        hi = lo + 1.0
    raw = (hi - lo) / n
    step = 10 ** np.floor(np.log10(raw))
    step *= min((m for m in (1, 2, 5, 10) if m * step >= raw), default=10)
    first = np.ceil(lo / step) * step
    return [float(v) for v in np.arange(first, hi + 1e-9 * step, step)]


class _Frame:
    """Maps data to pixels inside the plot area and draws axes, ticks and labels."""

    def __init__(self, xlim: tuple[float, float], ylim: tuple[float, float]) -> None:
        self.x0, self.x1 = xlim if xlim[1] > xlim[0] else (xlim[0], xlim[0] + 1)
        self.y0, self.y1 = ylim if ylim[1] > ylim[0] else (ylim[0] - 1, ylim[0] + 1)

    def px(self, x: np.ndarray) -> np.ndarray:
        return M_LEFT + (np.asarray(x) - self.x0) / (self.x1 - self.x0) * (W - M_LEFT - M_RIGHT)

    def py(self, y: np.ndarray) -> np.ndarray:
        scale = (H - M_TOP - M_BOTTOM) / (self.y1 - self.y0)
        return H - M_BOTTOM - (np.asarray(y) - self.y0) * scale

    def axes(self, title: str, xlabel: str, ylabel: str) -> list[str]:
        out = [f'<rect x="{M_LEFT}" y="{M_TOP}" width="{W - M_LEFT - M_RIGHT}" '
               f'height="{H - M_TOP - M_BOTTOM}" fill="none" stroke="#333"/>',
               f'<text x="{W / 2}" y="20" text-anchor="middle" '
               f'font-size="14">{escape(title)}</text>',
               f'<text x="{W / 2}" y="{H - 10}" text-anchor="middle">{escape(xlabel)}</text>',
               f'<text x="16" y="{H / 2}" text-anchor="middle" '
               f'transform="rotate(-90 16 {H / 2})">{escape(ylabel)}</text>']
        for v in _ticks(self.x0, self.x1):
            x = float(self.px(v))
            out.append(f'<line x1="{x:.1f}" y1="{H - M_BOTTOM}" x2="{x:.1f}" '
                       f'y2="{H - M_BOTTOM + 4}" stroke="#333"/>'
                       f'<text x="{x:.1f}" y="{H - M_BOTTOM + 17}" '
                       f'text-anchor="middle">{v:g}</text>')
        for v in _ticks(self.y0, self.y1):
            y = float(self.py(v))
            out.append(f'<line x1="{M_LEFT - 4}" y1="{y:.1f}" x2="{M_LEFT}" y2="{y:.1f}" '
                       f'stroke="#333"/><text x="{M_LEFT - 7}" y="{y + 4:.1f}" '
                       f'text-anchor="end">{v:g}</text>')
        return out


def _document(body: list[str]) -> str:
    return (f'<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" '
            f'viewBox="0 0 {W} {H}" font-family="sans-serif" font-size="11">'
            f'<rect width="{W}" height="{H}" fill="white"/>' + "".join(body) + "</svg>\n")


def line_chart(series: Sequence[tuple[Sequence[float], Sequence[float], str]], *, title: str,
               xlabel: str, ylabel: str, markers: bool = False,
               hlines: Sequence[tuple[float, str]] = ()) -> str:
    """Series ``(x, y, label)`` as polylines (and dots), with optional labelled horizontal lines."""
    xs = np.concatenate([np.asarray(s[0], float) for s in series])
    ys = np.concatenate([np.asarray(s[1], float) for s in series] + [[h for h, _ in hlines]])
    pad = 0.05 * (ys.max() - ys.min() or 1.0)
    frame = _Frame((xs.min(), xs.max()), (ys.min() - pad, ys.max() + pad))
    body = frame.axes(title, xlabel, ylabel)
    for i, (x, y, label) in enumerate(series):
        colour = COLOURS[i % len(COLOURS)]
        x, y = _thin(np.asarray(x, float), np.asarray(y, float))
        pts = " ".join(f"{a:.1f},{b:.1f}" for a, b in zip(frame.px(x), frame.py(y), strict=True))
        body.append(f'<polyline points="{pts}" fill="none" stroke="{colour}" stroke-width="1.3"/>')
        if markers:
            body += [f'<circle cx="{a:.1f}" cy="{b:.1f}" r="3" fill="{colour}"/>'
                     for a, b in zip(frame.px(x), frame.py(y), strict=True)]
        body.append(f'<text x="{W - M_RIGHT - 6}" y="{M_TOP + 14 + 14 * i}" text-anchor="end" '
                    f'fill="{colour}">{escape(label)}</text>')
    for value, label in hlines:
        y = float(frame.py(value))
        body.append(f'<line x1="{M_LEFT}" y1="{y:.1f}" x2="{W - M_RIGHT}" y2="{y:.1f}" '
                    f'stroke="#777" stroke-dasharray="5,4"/><text x="{M_LEFT + 4}" '
                    f'y="{y - 4:.1f}" fill="#555">{escape(label)}</text>')
    return _document(body)


def _thin(x: np.ndarray, y: np.ndarray, n_max: int = 1500) -> tuple[np.ndarray, np.ndarray]:
    """Keep at most ``n_max`` points, each block's min and max, so peaks stay visible."""
    if x.size <= n_max:
        return x, y
    block = int(np.ceil(2 * x.size / n_max))
    idx = []
    for start in range(0, x.size, block):
        seg = y[start:start + block]
        idx += sorted({start + int(np.argmin(seg)), start + int(np.argmax(seg))})
    return x[idx], y[idx]


def heat_map(x: Sequence[float], y: Sequence[float], z: np.ndarray, *, title: str, xlabel: str,
             ylabel: str, unit: str, max_cells: tuple[int, int] = (400, 200)) -> str:
    """Matrix ``z`` (len(y), len(x)) on axes x, y, coloured with viridis; block-max downsampled."""
    x, y, z = np.asarray(x, float), np.asarray(y, float), np.asarray(z, float)
    z = _block_max(_block_max(z, max_cells[0], axis=1), max_cells[1], axis=0)
    xs = np.linspace(x[0], x[-1], z.shape[1] + 1)
    ys = np.linspace(y[0], y[-1], z.shape[0] + 1)
    frame = _Frame((xs[0], xs[-1]), (ys[0], ys[-1]))
    lo, hi = float(np.nanmin(z)), float(np.nanmax(z))
    rgb = _colours(z[::-1], lo, hi)  # image rows run top (high y) to bottom
    x_px, y_px = float(frame.px(xs[0])), float(frame.py(ys[-1]))
    w_px, h_px = float(frame.px(xs[-1])) - x_px, float(frame.py(ys[0])) - y_px
    body = [f'<image x="{x_px:.1f}" y="{y_px:.1f}" width="{w_px:.1f}" height="{h_px:.1f}" '
            f'preserveAspectRatio="none" style="image-rendering:pixelated" '
            f'href="data:image/png;base64,{_png_base64(rgb)}"/>']
    body += frame.axes(title, xlabel, ylabel)
    body.append(f'<text x="{W - M_RIGHT}" y="{M_TOP - 6}" text-anchor="end">'
                f'{escape(unit)}: {lo:.3g} (dark) .. {hi:.3g} (yellow)</text>')
    return _document(body)


def _block_max(z: np.ndarray, n_max: int, axis: int) -> np.ndarray:
    n = z.shape[axis]
    if n <= n_max:
        return z
    starts = np.arange(0, n, int(np.ceil(n / n_max)))
    return np.maximum.reduceat(z, starts, axis=axis)


def _colours(z: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """(n, m, 3) uint8 viridis colours of z scaled to [lo, hi]."""
    s = np.zeros_like(z) if hi <= lo else np.nan_to_num((z - lo) / (hi - lo))
    pos = np.clip(s, 0, 1) * (len(_VIRIDIS) - 1)
    k = np.minimum(pos.astype(int), len(_VIRIDIS) - 2)
    rgb = _VIRIDIS[k] + (pos - k)[..., None] * (_VIRIDIS[k + 1] - _VIRIDIS[k])
    return np.round(rgb).astype(np.uint8)


def _png_base64(rgb: np.ndarray) -> str:
    """Base64 PNG (8-bit RGB, no filtering) of an (n, m, 3) uint8 image."""
    n, m, _ = rgb.shape
    raw = b"".join(b"\x00" + rgb[i].tobytes() for i in range(n))

    def chunk(tag: bytes, data: bytes) -> bytes:
        return (struct.pack(">I", len(data)) + tag + data
                + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF))

    png = (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", m, n, 8, 2, 0, 0, 0))
           + chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b""))
    return base64.b64encode(png).decode("ascii")
