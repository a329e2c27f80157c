"""Charts drawn with OpenCV (no plotting library): a labelled scatter plot and curves with
interval bands. Every chart is a ``[H, W, 3]`` uint8 BGR image.
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

__all__ = ["draw_scatter", "draw_curves", "draw_heatmap"]


def draw_scatter(points: Sequence[tuple[str, float, float]], xlabel: str, ylabel: str, title: str,
                 log_x: bool = False, size: tuple[int, int] = (640, 480)) -> Any:
    """A labelled scatter plot as a ``[H, W, 3]`` uint8 BGR image drawn with OpenCV."""
    import cv2
    import numpy as np

    w, h = size
    img = np.full((h, w, 3), 255, np.uint8)
    x0, y0, x1, y1 = 70, 40, w - 20, h - 50  # plot area (pixels)
    tx = (lambda v: math.log10(max(v, 1.0))) if log_x else (lambda v: v)  # noqa: E731
    xs, ys = [tx(p[1]) for p in points], [p[2] for p in points]
    lo_x, hi_x = (min(xs), max(xs)) if xs else (0.0, 1.0)
    lo_y, hi_y = (min(0.0, *ys), max(ys)) if ys else (0.0, 1.0)
    pad_x, pad_y = (hi_x - lo_x) * 0.1 or 0.5, (hi_y - lo_y) * 0.1 or 0.05
    lo_x, hi_x, lo_y, hi_y = lo_x - pad_x, hi_x + pad_x, lo_y, hi_y + pad_y
    px = lambda v: int(x0 + (v - lo_x) / (hi_x - lo_x) * (x1 - x0))  # noqa: E731
    py = lambda v: int(y1 - (v - lo_y) / (hi_y - lo_y) * (y1 - y0))  # noqa: E731
    cv2.rectangle(img, (x0, y0), (x1, y1), (0, 0, 0), 1)
    font = cv2.FONT_HERSHEY_SIMPLEX
    for k in range(5):  # axis ticks
        vx, vy = lo_x + (hi_x - lo_x) * k / 4, lo_y + (hi_y - lo_y) * k / 4
        label_x = f"{10 ** vx / 1e6:.2f}M" if log_x else f"{vx:.2f}"
        cv2.putText(img, label_x, (px(vx) - 20, y1 + 18), font, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
        cv2.putText(img, f"{vy:.3f}", (x0 - 50, py(vy) + 4), font, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, title, (x0, y0 - 15), font, 0.55, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, xlabel, ((x0 + x1) // 2 - 60, h - 12), font, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, ylabel, (5, 25), font, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    palette = [(200, 60, 0), (0, 140, 255), (40, 160, 40), (0, 0, 220), (160, 40, 160), (120, 120, 0), (80, 80, 80)]
    for k, ((name, _, yv), xv) in enumerate(zip(points, xs)):
        c = palette[k % len(palette)]
        cv2.circle(img, (px(xv), py(yv)), 6, c, -1, cv2.LINE_AA)
        width = cv2.getTextSize(name, font, 0.4, 1)[0][0]
        tx = px(xv) + 8 if px(xv) + 8 + width < img.shape[1] - 2 else px(xv) - 8 - width  # keep labels inside
        cv2.putText(img, name, (tx, py(yv) - 6 + 12 * (k % 2)), font, 0.4, c, 1, cv2.LINE_AA)
    return img


def draw_curves(series: Mapping[str, Sequence[tuple[float, float, float, float]]], xlabel: str, ylabel: str, title: str,
                log2_x: bool = True, size: tuple[int, int] = (640, 480), x_format: str = "{:g}x") -> Any:
    """Lines with interval bars, ``{name: [(x, y, lo, hi), ...]}``, as a ``[H, W, 3]`` uint8 BGR image (OpenCV);
    ``x_format``: the x ticks' labels."""
    import cv2
    import numpy as np

    w, h = size
    img = np.full((h, w, 3), 255, np.uint8)
    x0, y0, x1, y1 = 70, 60, w - 150, h - 50  # plot area (pixels); the legend sits to the right
    tx = (lambda v: math.log2(v)) if log2_x else (lambda v: v)  # noqa: E731
    pts = [p for v in series.values() for p in v]
    if not pts:
        raise ValueError("draw_curves: no points")
    lo_x, hi_x = min(tx(p[0]) for p in pts), max(tx(p[0]) for p in pts)
    lo_y, hi_y = min(p[2] for p in pts), max(p[3] for p in pts)
    pad_x, pad_y = (hi_x - lo_x) * 0.08 or 0.5, (hi_y - lo_y) * 0.1 or 0.05
    lo_x, hi_x, lo_y, hi_y = lo_x - pad_x, hi_x + pad_x, lo_y - pad_y, hi_y + pad_y
    px = lambda v: int(x0 + (tx(v) - lo_x) / (hi_x - lo_x) * (x1 - x0))  # noqa: E731
    py = lambda v: int(y1 - (v - lo_y) / (hi_y - lo_y) * (y1 - y0))  # noqa: E731
    cv2.rectangle(img, (x0, y0), (x1, y1), (0, 0, 0), 1)
    font = cv2.FONT_HERSHEY_SIMPLEX
    for xv in sorted({p[0] for p in pts}):
        cv2.putText(img, x_format.format(xv), (px(xv) - 8, y1 + 18), font, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    for k in range(5):
        vy = lo_y + (hi_y - lo_y) * k / 4
        cv2.putText(img, f"{vy:.3f}", (x0 - 50, py(vy) + 4), font, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, title, (5, 18), font, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, xlabel, ((x0 + x1) // 2 - 120, h - 12), font, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, ylabel, (5, 42), font, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    palette = [(200, 60, 0), (0, 140, 255), (40, 160, 40), (0, 0, 220), (160, 40, 160), (120, 120, 0)]
    for k, (name, line) in enumerate(series.items()):
        c = palette[k % len(palette)]
        for (xa, ya, _, _), (xb, yb, _, _) in zip(line, line[1:]):
            cv2.line(img, (px(xa), py(ya)), (px(xb), py(yb)), c, 2, cv2.LINE_AA)
        for xv, yv, lo, hi in line:
            cv2.line(img, (px(xv) + 3 * k, py(lo)), (px(xv) + 3 * k, py(hi)), c, 1, cv2.LINE_AA)
            cv2.circle(img, (px(xv), py(yv)), 5, c, -1, cv2.LINE_AA)
        for n, part in enumerate(_wrap(name, 20)):  # the legend, wrapped into the right margin
            cv2.putText(img, part, (x1 + 8, y0 + 20 + 44 * k + 16 * n), font, 0.42, c, 1, cv2.LINE_AA)
    return img


def draw_heatmap(values: Sequence[Sequence[float]], rows: Sequence[str], cols: Sequence[str], title: str,
                 cell: tuple[int, int] = (84, 34)) -> Any:
    """A table of numbers coloured from red (the lowest) to green (the highest), each cell printed (NaN: grey,
    blank), as a ``[H, W, 3]`` uint8 BGR image (OpenCV). ``values`` is [len(rows)][len(cols)]."""
    import cv2
    import numpy as np

    v = np.asarray(values, dtype=float).reshape(len(rows), len(cols))
    finite = v[np.isfinite(v)]
    lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    font, cw, ch = cv2.FONT_HERSHEY_SIMPLEX, cell[0], cell[1]
    left = 12 + max((cv2.getTextSize(r, font, 0.42, 1)[0][0] for r in rows), default=0)
    top = 70
    img = np.full((top + ch * len(rows) + 10, left + cw * len(cols) + 10, 3), 255, np.uint8)
    cv2.putText(img, title, (5, 18), font, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    for j, name in enumerate(cols):
        cv2.putText(img, name, (left + cw * j + 3, top - 8 - 14 * (j % 2)), font, 0.38, (0, 0, 0), 1, cv2.LINE_AA)
    for i, name in enumerate(rows):
        y = top + ch * i
        cv2.putText(img, name, (5, y + ch // 2 + 5), font, 0.42, (0, 0, 0), 1, cv2.LINE_AA)
        for j in range(len(cols)):
            x, val = left + cw * j, v[i, j]
            t = 0.5 if not np.isfinite(val) or hi == lo else (val - lo) / (hi - lo)
            colour = (200, 200, 200) if not np.isfinite(val) else (60, int(80 + 160 * t), int(220 - 160 * t))
            cv2.rectangle(img, (x, y), (x + cw - 2, y + ch - 2), colour, -1)
            if np.isfinite(val):
                cv2.putText(img, f"{val:.3f}", (x + 10, y + ch // 2 + 5), font, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    return img


def _wrap(text: str, width: int) -> list[str]:
    """``text`` in lines of at most ``width`` characters, broken at spaces (at most 2 lines)."""
    lines: list[str] = []
    for word in text.split():
        if lines and len(lines[-1]) + 1 + len(word) <= width:
            lines[-1] += " " + word
        else:
            lines.append(word)
    return lines[:1] + [" ".join(lines[1:])] if len(lines) > 2 else lines
