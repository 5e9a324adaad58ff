"""Top-view drawing of the arm: a small numpy rasteriser for ``rgb_array``, pygame for ``human``.

Drawing into a numpy array keeps ``rgb_array`` free of any display or optional
dependency; ``human`` mode only blits the finished frame with pygame.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from underactuated2r.model import ArmParameters

__all__ = [
    "BACKGROUND",
    "GHOST",
    "GRID",
    "JOINT",
    "LINK1",
    "LINK2",
    "PASSIVE_JOINT",
    "TORQUE_NEG",
    "TORQUE_POS",
    "ArmRenderer",
]

BACKGROUND = np.array([250, 250, 247], dtype=np.uint8)
LINK1 = np.array([31, 78, 121], dtype=np.uint8)
LINK2 = np.array([67, 142, 192], dtype=np.uint8)
GHOST = np.array([205, 214, 222], dtype=np.uint8)
JOINT = np.array([40, 40, 40], dtype=np.uint8)
PASSIVE_JOINT = np.array([230, 230, 230], dtype=np.uint8)
TORQUE_POS = np.array([204, 85, 0], dtype=np.uint8)
TORQUE_NEG = np.array([0, 128, 96], dtype=np.uint8)
GRID = np.array([232, 232, 228], dtype=np.uint8)


class ArmRenderer:
    def __init__(self, params: ArmParameters, size: int = 400, human: bool = False, fps: int = 50) -> None:
        self.params, self.size, self.fps = params, size, fps
        self.scale = 0.42 * size / (params.l1 + params.l2)
        ys, xs = np.mgrid[0:size, 0:size].astype(np.float64)
        self._xs, self._ys = xs, ys
        self._center = (size / 2.0, size / 2.0 - 0.05 * size)
        self._background = np.empty((size, size, 3), dtype=np.uint8)
        self._background[:] = BACKGROUND
        for radius in (params.l1, params.l1 + params.l2):
            ring = np.abs(np.hypot(xs - self._center[0], ys - self._center[1]) - radius * self.scale) < 0.8
            self._background[ring] = GRID
        self._screen: Any = None
        self._clock: Any = None
        if human:
            import pygame

            pygame.init()
            pygame.display.init()
            self._screen = pygame.display.set_mode((size, size))
            pygame.display.set_caption("Underactuated2R-v0")
            self._clock = pygame.time.Clock()

    def _points(self, theta1: float, theta2: float) -> tuple[tuple[float, float], ...]:
        cx, cy = self._center
        # Screen y grows downwards; the arm is drawn with theta measured counter-clockwise.
        x1 = cx + self.params.l1 * self.scale * math.cos(theta1)
        y1 = cy - self.params.l1 * self.scale * math.sin(theta1)
        x2 = x1 + self.params.l2 * self.scale * math.cos(theta1 + theta2)
        y2 = y1 - self.params.l2 * self.scale * math.sin(theta1 + theta2)
        return (cx, cy), (x1, y1), (x2, y2)

    def _segment(
        self,
        frame: NDArray[np.uint8],
        a: tuple[float, float],
        b: tuple[float, float],
        width: float,
        color: NDArray[np.uint8],
    ) -> None:
        ax, ay = a
        bx, by = b
        pad = width + 2
        x0, x1 = int(max(min(ax, bx) - pad, 0)), int(min(max(ax, bx) + pad, self.size))
        y0, y1 = int(max(min(ay, by) - pad, 0)), int(min(max(ay, by) + pad, self.size))
        xs, ys = self._xs[y0:y1, x0:x1], self._ys[y0:y1, x0:x1]
        dx, dy = bx - ax, by - ay
        length2 = dx * dx + dy * dy or 1.0
        t = np.clip(((xs - ax) * dx + (ys - ay) * dy) / length2, 0.0, 1.0)
        mask = np.hypot(xs - (ax + t * dx), ys - (ay + t * dy)) <= width / 2
        frame[y0:y1, x0:x1][mask] = color

    def _disc(self, frame: NDArray[np.uint8], c: tuple[float, float], radius: float, color: NDArray[np.uint8]) -> None:
        self._segment(frame, c, c, 2 * radius, color)

    def draw(
        self, state: NDArray[np.float64], target: NDArray[np.float64], torque_fraction: float
    ) -> NDArray[np.uint8]:
        frame = self._background.copy()
        width = 0.035 * self.size
        base, elbow, tip = self._points(float(target[0]), float(target[1]))
        self._segment(frame, base, elbow, width, GHOST)
        self._segment(frame, elbow, tip, width, GHOST)
        base, elbow, tip = self._points(float(state[0]), float(state[1]))
        self._segment(frame, base, elbow, width, LINK1)
        self._segment(frame, elbow, tip, width, LINK2)
        self._disc(frame, base, 0.03 * self.size, JOINT)
        self._disc(frame, elbow, 0.022 * self.size, JOINT)
        self._disc(frame, elbow, 0.012 * self.size, PASSIVE_JOINT)
        # Torque bar along the bottom edge: right of centre for positive torque.
        frac = float(np.clip(torque_fraction, -1.0, 1.0))
        y = self.size - 0.06 * self.size
        half = 0.45 * self.size
        mid = self.size / 2
        self._segment(frame, (mid - half, y), (mid + half, y), 0.012 * self.size, GRID)
        if abs(frac) > 1e-3:
            self._segment(
                frame, (mid, y), (mid + frac * half, y), 0.03 * self.size, TORQUE_POS if frac > 0 else TORQUE_NEG
            )
        self._segment(frame, (mid, y - 0.025 * self.size), (mid, y + 0.025 * self.size), 2, JOINT)
        return frame

    def show(self, frame: NDArray[np.uint8]) -> None:
        import pygame

        pygame.event.pump()
        surface = pygame.surfarray.make_surface(np.transpose(frame, (1, 0, 2)))
        self._screen.blit(surface, (0, 0))
        pygame.display.flip()
        self._clock.tick(self.fps)

    def close(self) -> None:
        if self._screen is not None:
            import pygame

            pygame.display.quit()
            pygame.quit()
            self._screen = None
