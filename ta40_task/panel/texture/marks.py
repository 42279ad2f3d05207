"""Decorations of the interfaces (hot stabs, valves): the painted ring, the ID plate and the
kind-specific markings, and the boxes they occupy (kept clear of other elements)."""

from __future__ import annotations

import math

import cv2
import numpy as np

from ta40_task.panel.texture.draw import (
    _BLACK,
    _WHITE,
    Box,
    _arc,
    _bevel_rect,
    _circle,
    _Ctx,
    _fill_rect,
    _line,
    _poly,
    _text_fit,
)
from ta40_task.panel.texture.spec import (
    MARK_RING_RGB,
    MarkKind,
    PanelMark,
    PanelTextureSpec,
    panel_xy_to_px,
)

# --------------------------------------------------------------------------------------------
# Interface decorations


def _mark_geometry(mark: PanelMark, spec: PanelTextureSpec, s: float) -> dict[str, object]:
    c = panel_xy_to_px(spec, np.array(mark.center_m)) - 0.5
    r = mark.radius_m * 1000.0 * s
    ring_w = min(max(0.3 * r, 8 * s), 20 * s)
    r_in = r + 2 * s
    r_out = r_in + ring_w
    return {"c": (float(c[0]), float(c[1])), "r": r, "r_in": r_in, "r_out": r_out}


def _mark_boxes(mark: PanelMark, g: dict[str, object], img_h: int, s: float) -> dict[str, Box]:
    cu, cv = g["c"]
    r_out = g["r_out"]
    plate_w = min(max(1.6 * r_out, 70 * s), 200 * s)
    plate_h = 24 * s
    below = cv + r_out + 6 * s + plate_h < img_h
    if below:
        id_box = (
            cu - plate_w / 2,
            cv + r_out + 6 * s,
            cu + plate_w / 2,
            cv + r_out + 6 * s + plate_h,
        )
    else:
        id_box = (
            cu - plate_w / 2,
            cv - r_out - 6 * s - plate_h,
            cu + plate_w / 2,
            cv - r_out - 6 * s,
        )
    boxes = {"ring": (cu - r_out, cv - r_out, cu + r_out, cv + r_out), "id": id_box}
    if mark.kind is MarkKind.VALVE:
        ra = r_out + 10 * s
        boxes["arc"] = (cu - ra - 45 * s, cv - ra - 16 * s, cu + ra + 45 * s, cv)
    else:
        side_w = 48 * s
        boxes["hs"] = (
            cu - max(0.9 * r_out, 40 * s),
            cv - r_out - 30 * s,
            cu + max(0.9 * r_out, 40 * s),
            cv - r_out - 6 * s,
        )
        boxes["left"] = (cu - r_out - 6 * s - side_w, cv - 9 * s, cu - r_out - 6 * s, cv + 9 * s)
        boxes["right"] = (cu + r_out + 6 * s, cv - 9 * s, cu + r_out + 6 * s + side_w, cv + 9 * s)
    return boxes


def _draw_mark(img: np.ndarray, mark: PanelMark, spec: PanelTextureSpec, ctx: _Ctx) -> None:
    rng, s = ctx.rng, ctx.s
    g = _mark_geometry(mark, spec, s)
    boxes = _mark_boxes(mark, g, img.shape[0], s)
    c, r, r_in, r_out = g["c"], g["r"], g["r_in"], g["r_out"]
    ring = MARK_RING_RGB[mark.kind]
    _circle(img, (c[0] + 2 * s, c[1] + 3 * s), r_out + 1.5 * s, (30, 30, 30))
    _circle(img, c, r_out + 1.2 * s, _BLACK)
    _circle(img, c, r_out, ring)
    _circle(img, c, r_in, _BLACK)
    # Plain mounting face: the 3-D interface model sits here.
    _circle(img, c, r, (112, 114, 118))
    for k in range(4):  # white index ticks on the ring at 0/90/180/270 degrees
        a = k * math.pi / 2
        p0 = (c[0] + (r_in + 1.5 * s) * math.cos(a), c[1] + (r_in + 1.5 * s) * math.sin(a))
        p1 = (c[0] + (r_out - 1.5 * s) * math.cos(a), c[1] + (r_out - 1.5 * s) * math.sin(a))
        _line(img, p0, p1, _WHITE, 1.5 * s)
    id_box = boxes["id"]
    bg, ink = (_WHITE, _BLACK) if mark.kind is MarkKind.HOT_STAB else (_BLACK, _WHITE)
    _fill_rect(
        img,
        (id_box[0] + 1.5 * s, id_box[1] + 2 * s, id_box[2] + 1.5 * s, id_box[3] + 2 * s),
        (30, 30, 30),
    )
    _fill_rect(img, id_box, bg)
    _bevel_rect(img, id_box, bg, 0.6 * s)
    _text_fit(
        img,
        mark.name,
        (id_box[0] + 4 * s, id_box[1] + 3 * s, id_box[2] - 4 * s, id_box[3] - 3 * s),
        ink,
        cv2.FONT_HERSHEY_DUPLEX,
        0.12,
    )
    if mark.kind is MarkKind.VALVE:
        ra = r_out + 10 * s
        arc_col = _WHITE if rng.random() < 0.5 else _BLACK
        _arc(img, (c[0] + 0.8 * s, c[1] + 1.2 * s), ra, 225, 315, (30, 30, 30), 3 * s)
        _arc(img, c, ra, 225, 315, arc_col, 3 * s)
        for a_deg, sgn in ((225.0, -1.0), (315.0, 1.0)):
            a = math.radians(a_deg)
            p = np.array([c[0] + ra * math.cos(a), c[1] + ra * math.sin(a)])
            tangent = sgn * np.array([-math.sin(a), math.cos(a)])  # direction of travel
            nrm = np.array([math.cos(a), math.sin(a)])
            hl = 9 * s
            _poly(img, [p + hl * tangent, p + 0.6 * hl * nrm, p - 0.6 * hl * nrm], arc_col)
        # Valves open anticlockwise (left end) and close clockwise (right end).
        lu = c[0] - ra * math.cos(math.radians(45))
        lv = c[1] - ra * math.sin(math.radians(45))
        _text_fit(
            img,
            "OPEN",
            (lu - 44 * s, lv - 14 * s, lu - 4 * s, lv - 1 * s),
            arc_col,
            cv2.FONT_HERSHEY_SIMPLEX,
            0.12,
            align="right",
        )
        ru = c[0] + ra * math.cos(math.radians(45))
        _text_fit(
            img,
            "CLOSE",
            (ru + 4 * s, lv - 14 * s, ru + 44 * s, lv - 1 * s),
            arc_col,
            cv2.FONT_HERSHEY_SIMPLEX,
            0.12,
            align="left",
        )
        _text_fit(
            img,
            "90",
            (c[0] - 8 * s, c[1] - ra - 15 * s, c[0] + 8 * s, c[1] - ra - 4 * s),
            arc_col,
            cv2.FONT_HERSHEY_SIMPLEX,
            0.1,
        )
    else:
        hs = boxes["hs"]
        _fill_rect(
            img, (hs[0] + 1.5 * s, hs[1] + 2 * s, hs[2] + 1.5 * s, hs[3] + 2 * s), (30, 30, 30)
        )
        _fill_rect(img, hs, (200, 32, 28))
        _bevel_rect(img, hs, (200, 32, 28), 0.6 * s)
        _text_fit(
            img,
            "HOT STAB",
            (hs[0] + 4 * s, hs[1] + 4 * s, hs[2] - 4 * s, hs[3] - 4 * s),
            _WHITE,
            cv2.FONT_HERSHEY_DUPLEX,
            0.12,
        )
        bar, psi = ((207, 3000), (345, 5000), (690, 10000))[rng.integers(3)]
        for key, text in (("left", f"WP {bar} BAR"), ("right", f"{psi} PSI")):
            b = boxes[key]
            _fill_rect(img, b, _WHITE)
            _bevel_rect(img, b, _WHITE, 0.5 * s)
            _text_fit(
                img,
                text,
                (b[0] + 2 * s, b[1] + 3 * s, b[2] - 2 * s, b[3] - 3 * s),
                _BLACK,
                cv2.FONT_HERSHEY_SIMPLEX,
            )
