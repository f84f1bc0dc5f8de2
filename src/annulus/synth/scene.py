"""The scene a camera films: body states at any time (also before release), the base and light
in the building frame, each camera's stated and true pose, and the exact image of the base's
circles.

Conventions (WORLD.md): B is the building frame, body x_b points from the base toward the nose,
y_b toward the roll fiducial, z_b = x_b × y_b. The base plane lies `Model.cg_to_base_ft` behind
the c.g. along -x_b; the light sits `light_depth_in` forward of the base plane on the axis
(off it by `offset_in` at `az_deg` from y_b toward z_b with the effect ``light_offset``).
Pixels: (u, v) = (column, row), origin at the centre of pixel (0, 0), via
`annulus.geometry.camera.Camera`.

Before release the model hangs at the release point in its release attitude, spinning at the
roll rate about x_b (it is spun up on the rig); from t = 0 the 6-DOF trajectory takes over.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass, replace

import numpy as np

from annulus.geometry.camera import Camera, look_at_rotation
from annulus.geometry.conic import circle_conic, conic_to_ellipse
from annulus.geometry.silhouette import NOSE_RADIUS_IN, meridian
from annulus.physics.rigid import axis_angle_matrix
from annulus.physics.sixdof import Trajectory
from annulus.world.registry import WORLD, CameraSpec, Model, Pose

IN = 1.0 / 12.0  # ft per inch

TOP_ORDER = ("mitchel6", "mitchel10", "milliken6", "milliken10")  # camera_pose_error's index
POSITION_JITTER_FT = 0.3   # per component, uniform, of each default camera position
LOOK_AT_JITTER_FT = 0.5    # per component, uniform, of each default look-at point


def stable_id(name: str) -> int:
    """A process-independent integer for a name (Python's hash() is salted per process)."""
    return zlib.crc32(name.encode("utf-8"))


def rng_for(seed: int, *keys: str | int) -> np.random.Generator:
    """A generator determined by the drop seed and a path of keys (camera, purpose, frame)."""
    ent = [int(seed)] + [stable_id(k) if isinstance(k, str) else int(k) for k in keys]
    return np.random.default_rng(np.random.SeedSequence(ent))


@dataclass(frozen=True)
class SideLook:
    """How side-camera footage may differ from the reader's own model where WORLD.md leaves
    it open (for tests of the reader; the default changes nothing, and nothing of it reaches
    the clips' sidecars or the manifest).

    The outline: offsets to the base radius, the nose cap's radius, the cone's half angle,
    the base edge's rounding radius (a sharp edge takes a positive one as a small rounding)
    and the nose-to-base length; the base plane stays where the c.g. and the bench put it.
    The edge: `edge_soft_px` > 0 draws each sub-exposure sample's edge as a logistic ramp of
    that scale in the signed distance to the outline (not the area coverage), and
    `edge_gamma` != 1 maps the pixel's coverage c to c ** gamma (an edge profile that is not
    symmetric about the outline). `lens_sigma_px` replaces the film's lens blur (WORLD.md:
    0.6-1.2 px) on side cameras. `wall_texture` scales the far wall's faint texture (WORLD.md
    gives the wall's reflectance only; 0 is a uniform wall). `vignette_after_weave` fixes the
    vignetting to the scan instead of the picture (the gate weave does not move it)."""

    base_radius_in: float = 0.0
    nose_radius_in: float = 0.0
    half_angle_deg: float = 0.0
    edge_radius_in: float = 0.0
    nose_to_base_in: float = 0.0
    edge_soft_px: float = 0.0
    edge_gamma: float = 1.0
    lens_sigma_px: float | None = None
    wall_texture: float = 1.0
    vignette_after_weave: bool = False

    @property
    def outline_changed(self) -> bool:
        return any((self.base_radius_in, self.nose_radius_in, self.half_angle_deg,
                    self.edge_radius_in, self.nose_to_base_in))

    def outline_model(self, model: Model) -> Model:
        """The model with the outline's offsets (its c.g. distance from the base is not
        used: the body keeps the true model's)."""
        return replace(model, d_in=model.d_in + 2.0 * self.base_radius_in,
                       half_angle_deg=model.half_angle_deg + self.half_angle_deg,
                       edge_radius_in=max(model.edge_radius_in + self.edge_radius_in, 0.0),
                       nose_to_base_in=model.nose_to_base_in + self.nose_to_base_in)


@dataclass(frozen=True)
class BodyStates:
    """Body states at a set of times: c.g. position r (n, 3) ft, velocity v (n, 3) ft/s,
    attitude R (n, 3, 3) body -> B, body rates omega_b (n, 3) rad/s."""

    t: np.ndarray
    r: np.ndarray
    v: np.ndarray
    R: np.ndarray
    omega_b: np.ndarray

    @property
    def xb(self) -> np.ndarray:
        return self.R[..., :, 0]

    @property
    def yb(self) -> np.ndarray:
        return self.R[..., :, 1]

    @property
    def zb(self) -> np.ndarray:
        return self.R[..., :, 2]


class Body:
    """A simulated drop's body: states at any time and the points the cameras see."""

    def __init__(self, traj: Trajectory, model: Model, light_offset_in: float = 0.0,
                 light_offset_az_deg: float = 0.0, look: SideLook | None = None):
        self.traj = traj
        self.model = model
        self.look = look or SideLook()
        self.cg_to_base_ft = model.cg_to_base_ft
        self.light_depth_ft = model.light_depth_in * IN
        az = math.radians(light_offset_az_deg)
        # light position relative to the base centre, body axes (x_b, y_b, z_b), ft
        self.light_body_ft = np.array([self.light_depth_ft,
                                       light_offset_in * IN * math.cos(az),
                                       light_offset_in * IN * math.sin(az)])
        r0, _, R0, w0 = traj.states_at(np.array([0.0]))
        self._r0, self._R0, self._w0 = r0[0], R0[0], w0[0]

    @property
    def t_net_s(self) -> float:
        return float(self.traj.t_net_s)

    def states(self, times) -> BodyStates:
        t = np.atleast_1d(np.asarray(times, float))
        r, v, R, w = self.traj.states_at(np.maximum(t, 0.0))
        pre = t < 0
        if np.any(pre):
            p = self._w0[0]
            for i in np.flatnonzero(pre):
                R[i] = self._R0 @ axis_angle_matrix([1.0, 0.0, 0.0], p * t[i])
            r[pre] = self._r0
            v[pre] = 0.0
            w[pre] = self._w0
        return BodyStates(t, r, v, R, w)

    def base_centre(self, s: BodyStates) -> np.ndarray:
        return s.r - self.cg_to_base_ft * s.xb

    def light(self, s: BodyStates) -> np.ndarray:
        return self.base_centre(s) + np.einsum("nij,j->ni", s.R, self.light_body_ft)


# ---------------------------------------------------------------- cameras and poses


def rotated_pose(pose: Pose, deg: float, az_deg: float) -> Pose:
    """The pose turned by `deg` about the camera centre, about an axis in the image plane at
    `az_deg` from the camera's x axis (columns) toward its y axis (rows)."""
    R = look_at_rotation(pose)
    az = math.radians(az_deg)
    axis_cam = np.array([math.cos(az), math.sin(az), 0.0])
    Q = axis_angle_matrix(axis_cam @ R, math.radians(deg))  # rotation in B
    Rt = R @ Q.T  # new camera axes (rows) = Q @ old axes
    C = np.asarray(pose.position_ft, float)
    dist = np.linalg.norm(np.asarray(pose.look_at_ft, float) - C)
    return Pose(tuple(float(x) for x in C), tuple(float(x) for x in C + dist * Rt[2]),
                tuple(float(x) for x in -Rt[1]))


def jittered_pose(spec: CameraSpec, seed: int) -> Pose:
    """This drop's pose of a camera: its default pose with a small per-drop variation
    (position +-0.3 ft, look-at +-0.5 ft per component, uniform), drawn from the seed."""
    g = rng_for(seed, spec.profile, "pose")
    p = np.asarray(spec.pose.position_ft) + g.uniform(-1, 1, 3) * POSITION_JITTER_FT
    a = np.asarray(spec.pose.look_at_ft) + g.uniform(-1, 1, 3) * LOOK_AT_JITTER_FT
    return Pose(tuple(float(round(x, 6)) for x in p), tuple(float(round(x, 6)) for x in a),
                spec.pose.image_up)


# ---------------------------------------------------------------- exact ellipse of a circle


def base_ellipse(cam: Camera, centre: np.ndarray, yb: np.ndarray, zb: np.ndarray,
                 radius_in: float) -> tuple[float, float, float, float, float]:
    """Exact image ellipse of the base circle of the given radius."""
    try:
        return conic_to_ellipse(circle_conic(cam, centre, np.cross(yb, zb), radius_in * IN))
    except np.linalg.LinAlgError:
        return (math.nan,) * 5


def base_faces(cam: Camera, centre: np.ndarray, xb: np.ndarray) -> bool:
    """True if the camera sees the base face (it lies on the -x_b side of the base plane)."""
    return float(np.dot(cam.C - centre, xb)) < 0.0


WORLD_RADII_IN = (WORLD.annulus_inner_radius_in, WORLD.annulus_outer_radius_in)


# ---------------------------------------------------------------- the body's outline


def body_profile(model: Model, n: int = 24,
                 look: SideLook | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Meridian of the body of revolution, (s, rho) in inches (`geometry.silhouette.meridian`:
    one outline for the renderer and the side-camera reader, unless `look` changes it),
    closed at the base centre so the convex hull of its surface points is the whole body."""
    if look is not None and look.outline_changed:
        s, rho = meridian(look.outline_model(model), n, NOSE_RADIUS_IN + look.nose_radius_in)
    else:
        s, rho = meridian(model, n)
    return np.append(s, 0.0), np.append(rho, 0.0)


def surface_points_body(model: Model, n_az: int = 48,
                        look: SideLook | None = None) -> np.ndarray:
    """Points on the body's surface (m, 3) in body axes relative to the base centre, ft."""
    s, rho = body_profile(model, look=look)
    az = np.linspace(0.0, 2 * math.pi, n_az, endpoint=False)
    pts = np.empty((len(s), n_az, 3))
    pts[..., 0] = s[:, None]
    pts[..., 1] = rho[:, None] * np.cos(az)[None, :]
    pts[..., 2] = rho[:, None] * np.sin(az)[None, :]
    return pts.reshape(-1, 3) * IN
