"""Gate weave, for both kinds of camera: the picture (not the margin) shifts by up to 1.5 px
and turns by up to 0.1 deg, smoothly from frame to frame. Over a 0.1-s window such a shift
moves the base centre's image by tenths of a pixel and tilts the measured flight path by
tenths of a degree, and it is a speed error of tenths of a percent at a side station, so it
is measured and taken out.

The background (floor and net for the top cameras, the wall for the side ones) is fixed in the
building, so each frame is registered against the clip's first frame, leaving out the model
and the release lamp. `reference` keeps what the first frame offers, `register` gives a frame's
(dx, dy, turn_deg) against it, `unweave` carries a measured point back. The shift is measured
one of two ways, by the background's texture (`reference(..., texture=)`):

- `patches` (the top cameras' floor and net, tens of DN): shifts of 96-px patches by phase
  correlation or a warm-started Gauss-Newton, and a shift and a turn fitted to them;
- `wall` (the side cameras' lit wall, under 1 % contrast: too faint for small patches): the
  whole picture at once by Gauss-Newton on block-averaged copies, with a smooth brightness
  change fitted beside the shift.

Convention: turn_deg is the picture's clockwise turn on the screen (+x toward +y): a
reference point x appears at M x in the frame, M = cv2.getRotationMatrix2D(principal point,
-turn_deg, 1) + (dx, dy), the renderer's weave_deg being that call's angle (so the measured
turn is minus the truth's), and `unweave` inverts M. Measured positions are
carried back to the first frame's picture (a constant offset of at most the first frame's
weave remains, far below what matters for the camera's pose).
"""

from __future__ import annotations

import math

from annulus.track.weave import patches, wall
from annulus.track.weave.patches import background_roi, with_background

__all__ = ["background_roi", "reference", "register", "unweave", "with_background"]

TEXTURES = ("patches", "wall")


def reference(image, picture_columns: tuple[int, int], principal_point: tuple[float, float],
              texture: str = "patches"):
    """What `register` needs of the first frame, for the background's `texture`; None (wall)
    when the picture is too dark or too bright to register."""
    if texture not in TEXTURES:
        raise ValueError(f"texture {texture!r} is not one of {TEXTURES}")
    kind = wall if texture == "wall" else patches
    return kind.reference(image, picture_columns, principal_point)


def register(image, ref, avoid, guess=None) -> tuple[float, float, float] | None:
    """(dx, dy, turn_deg) of this frame's picture against `ref`, or None when it could not be
    registered. `avoid`: a box (u0, u1, v0, v1) or a list of boxes to leave out (the model,
    the lamp). `guess` (the previous frame's weave) speeds up the registration
    (`patches.register`, `wall.register`)."""
    if avoid and not isinstance(avoid[0], (tuple, list)):
        avoid = [avoid]
    if isinstance(ref, wall.WallReference):
        return wall.register(image, ref, avoid or (), guess=guess)
    return patches.register(image, ref, avoid, guess)


def unweave(u: float, v: float, shift: tuple[float, float, float],
            principal_point: tuple[float, float]) -> tuple[float, float]:
    """Position in the reference picture of a point seen at (u, v) in the weaved frame."""
    dx, dy, deg = shift
    cx, cy = principal_point
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    x, y = u - cx - dx, v - cy - dy
    return cx + c * x + s * y, cy - s * x + c * y
