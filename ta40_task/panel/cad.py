"""``PanelCAD``: the panel as its drawings describe it, built from an environment file."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np

from ta40_task.kinematics.se3 import translate
from ta40_task.panel.interfaces import HotStabSpec, InterfaceKind, ValveClass4Spec
from ta40_task.panel.texture import (
    MarkKind,
    PanelMark,
    PanelTextureSpec,
    TextureStyle,
    ensure_texture_png,
    make_panel_texture,
)

if TYPE_CHECKING:  # the CAD reads an environment file's panel section; the schema sits above
    from ta40_task.config import EnvConfig


@dataclasses.dataclass(frozen=True)
class InterfaceCAD:
    """One receptacle on the panel.

    Attributes:
        name: Its tag, e.g. ``HS-1``.
        kind: Hot stab or class-4 valve.
        spec: Its geometry.
        T_panel_iface: Pose of the interface frame (mouth centre, z out of the panel) in the
            panel frame, (4, 4), metres.
    """

    name: str
    kind: InterfaceKind
    spec: HotStabSpec | ValveClass4Spec
    T_panel_iface: np.ndarray

    @property
    def center_m(self) -> tuple[float, float]:
        """Position on the face, (x, y), metres."""
        return float(self.T_panel_iface[0, 3]), float(self.T_panel_iface[1, 3])

    @property
    def stop_depth_m(self) -> float | None:
        """How far behind the mouth a stop holds the seated tool's nose, metres: a hot stab's
        bore bottom; None for a valve (its tool meets nothing along its axis)."""
        return self.spec.insertion_depth_m if isinstance(self.spec, HotStabSpec) else None


@dataclasses.dataclass(frozen=True)
class PanelCAD:
    """The panel's face and interfaces.

    Attributes:
        size_m: Face width and height, metres.
        thickness_m: Plate thickness.
        texture_spec: The generated face texture's spec, or None for an image file.
        texture_file: The face image file, or None for a generated texture.
        interfaces: The receptacles, by name.
    """

    size_m: tuple[float, float]
    thickness_m: float
    texture_spec: PanelTextureSpec | None
    texture_file: Path | None
    interfaces: dict[str, InterfaceCAD]

    @classmethod
    def from_config(cls, cfg: EnvConfig) -> PanelCAD:
        """The panel described by an environment file."""
        p = cfg.site.panel
        interfaces: dict[str, InterfaceCAD] = {}
        marks = []
        for iface in p.interfaces:
            x, y = iface.center_m
            if InterfaceKind(iface.kind.value) is InterfaceKind.HOT_STAB:
                spec = HotStabSpec()
                kind, mark = InterfaceKind.HOT_STAB, MarkKind.HOT_STAB
                protrusion = spec.insertion_depth_m + 0.02
            else:
                defaults = ValveClass4Spec()
                spec = ValveClass4Spec(
                    breakout_torque_nm=iface.breakout_torque_nm or defaults.breakout_torque_nm,
                    running_torque_nm=iface.running_torque_nm or defaults.running_torque_nm,
                )
                kind, mark = InterfaceKind.VALVE_CLASS4, MarkKind.VALVE
                protrusion = spec.bucket_depth_m + spec.paddle_height_m + 0.03
            marks.append(PanelMark(iface.name, iface.center_m, spec.outer_radius_m, mark))
            interfaces[iface.name] = InterfaceCAD(
                iface.name, kind, spec, translate(x, y, protrusion)
            )
        tex_file = None
        tex_spec = None
        if p.texture.file is not None:
            tex_file = (Path(cfg.source).parent / p.texture.file).resolve()
        else:
            tex_spec = PanelTextureSpec(
                width_m=p.size_m[0], height_m=p.size_m[1], px_per_mm=p.texture.px_per_mm,
                seed=p.texture.seed, marks=tuple(marks), grime=p.texture.grime,
                style=TextureStyle(p.texture.style.value),
            )  # fmt: skip
        return cls(p.size_m, p.thickness_m, tex_spec, tex_file, interfaces)

    def texture(self, cache_dir: Path | None = None) -> np.ndarray:
        """The face image, (H, W, 3) uint8 RGB; row 0 is the top edge, column 0 the left.

        Args:
            cache_dir: Where a procedural texture's PNG is cached (drawn once, then read back);
                None draws it every time.
        """
        path = self.texture_file
        if self.texture_spec is not None:
            if cache_dir is None:
                return make_panel_texture(self.texture_spec)
            path = ensure_texture_png(self.texture_spec, Path(cache_dir))
        img = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if img is None:
            raise FileNotFoundError(f"{path}: cannot read the panel texture")
        return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)

    def map_exclusions(self, margin_m: float = 0.01) -> tuple[tuple[float, float, float], ...]:
        """Discs ``(x, y, r)`` around the interfaces, which stand out of the face and hide it.

        The margin is small: from a given view an interface hides only part of the face around
        it, and those map points then find no match (their descriptors differ from what the
        camera sees) or fail the robust fit. A 60 mm margin left the wrist camera no map points
        in the last centimetres of an insertion, so that every fix there failed."""
        return tuple(
            (*i.center_m, i.spec.outer_radius_m + margin_m) for i in self.interfaces.values()
        )
