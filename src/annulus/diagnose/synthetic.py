"""Diagnosis inputs made at the measurement level: the simulator plus the four top cameras'
measurement noise, with the two effects that live in the pictures rather than the motion
(a light off the axis, a camera whose pose is off) applied where the cameras would see them.

Per camera and frame the light gives ξ_L and the annulus's shape ξ_E, each the true ξ (the
axis against the c.g.'s path over the ground) plus AR(1) noise; the ellipse's noise is
``ellipse_factor`` times the light's. A light offset adds the body-fixed vector
δ·exp(-i·roll), δ = atan(offset/L), to ξ_L only; a pose error adds a constant vector to both
of one camera's estimates. Each camera's tilt is the inverse-variance mean of the two; the
cameras are checked against each other with fusion's own consensus (`fuse.consensus`) and the
kept ones averaged into the fused ξ. The 6-in cameras see the model from ``t0_s``, the 10-in
ones from ``t_four_s``. With ``path_noise_ft`` the fused c.g.'s lateral path and the fall's
C_D come along as fusion gives them (`match.synthetic`'s noise models), the material of the
match fit's C_D and C_Lα (`aero`).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from annulus.diagnose.inputs import DiagnosisInput, Optics
from annulus.fuse.consensus import check_cameras
from annulus.match.forward import DropData
from annulus.match.synthetic import ar1_noise, fall_cd
from annulus.physics.observables import observables
from annulus.physics.sixdof import RELEASE_RATE_MAX, SimParams, release_cone_deg, simulate

TOPS = ("milliken6", "mitchel6", "milliken10", "mitchel10")


def synthetic_input(sp: SimParams, *, seed: int = 0, noise_deg: float = 0.07,
                    corr_time_s: float = 0.03, ellipse_factor: float = 3.0,
                    light_offset_in: float = 0.0, light_az_deg: float = 0.0,
                    pose_error_deg: float = 0.0, pose_az_deg: float = 0.0,
                    pose_camera: int = 0, t0_s: float = 1.5, t_four_s: float = 2.0,
                    fps: float = 100.0, p_noise_rps: float = 0.005,
                    roll_noise_deg: float = 0.5, path_noise_ft: float | None = None,
                    path_corr_s: float = 0.3) -> DiagnosisInput:
    """A diagnosis input of the drop `sp`. ``noise_deg`` is the fused per-component noise
    with all four cameras (each camera's light reading has twice that)."""
    rng = np.random.default_rng(seed)
    traj = simulate(sp)
    t = np.arange(t0_s, traj.t_net_s, 1.0 / fps)
    n = len(t)
    ob = observables(traj, t, air_relative=False)
    xi = ob["alpha_t_deg"].to_numpy() * np.exp(1j * np.radians(ob["phase_deg"].to_numpy()))
    roll = np.unwrap(np.radians(ob["roll_deg"].to_numpy()))
    delta = math.degrees(math.atan2(light_offset_in, sp.model.light_depth_in)) \
        * np.exp(1j * math.radians(light_az_deg))
    s_l = 2.0 * noise_deg
    s_e = ellipse_factor * s_l
    w_l, w_e = 1 / s_l ** 2, 1 / s_e ** 2
    s_c = 1 / math.sqrt(w_l + w_e)
    corr = corr_time_s * fps
    tilts, light, ell, seen, own = {}, {}, {}, {}, {}
    for k, cam in enumerate(TOPS):
        e = ar1_noise(rng, n, corr, size=4)
        pose = pose_error_deg * np.exp(1j * math.radians(pose_az_deg)) \
            if k == pose_camera else 0.0
        xl = xi + delta * np.exp(-1j * roll) + pose + s_l * (e[0] + 1j * e[1])
        xe = xi + pose + s_e * (e[2] + 1j * e[3])
        seen[cam] = t >= (t0_s if cam.endswith("6") else t_four_s)
        xc = np.where(seen[cam], (w_l * xl + w_e * xe) / (w_l + w_e), np.nan)
        light[cam], ell[cam] = xl, xe
        own[cam] = (t[seen[cam]], xc[seen[cam]])
        tilts[cam] = np.tan(np.radians(np.abs(xc)))[:, None] * np.column_stack(
            [np.cos(np.angle(xc)), np.sin(np.angle(xc))])
    kept, bias = check_cameras(t, tilts)
    num = sum(np.where(seen[c], (w_l * light[c] + w_e * ell[c]) / (w_l + w_e), 0) for c in kept)
    cnt = sum(seen[c].astype(float) for c in kept)
    ok = cnt > 0
    fused = num[ok] / cnt[ok]
    sig = s_c / np.sqrt(cnt[ok])
    roll_m = roll + math.radians(roll_noise_deg) * rng.standard_normal(n)
    p = ob["p_rps"].to_numpy() + p_noise_rps * rng.standard_normal(n)
    path = {}
    if path_noise_ft is not None:
        r = traj.states_at(t)[0]
        ep = ar1_noise(rng, n, path_corr_s * fps, size=2) * path_noise_ft
        path = {"cg_t_s": t, "cg_xy_ft": r[:, :2] + ep.T,
                "cg_sigma_ft": np.full(n, path_noise_ft), "cd_fall": fall_cd(sp, rng),
                "path_corr_s": path_corr_s}
    data = DropData(sp.model, float(np.median(p)), t[ok], fused, sig, None,
                    1.2533 * float(np.std(p)) / math.sqrt(n), **path)
    parts = [(t[seen[c]], (light[c] - ell[c])[seen[c]], roll_m[seen[c]],
              np.full(int(seen[c].sum()), k)) for k, c in enumerate(TOPS)]
    ot, od, orr, oc = (np.concatenate(z) for z in zip(*parts))
    return DiagnosisInput(data, roll_m[ok], t, p, Optics(ot, od, orr, oc),
                          {c: b.as_dict() for c, b in bias.items()},
                          np.full(int(ok.sum()), w_l / (w_l + w_e)), own)


BASE_MODELS = ("model1", "model3", "cone70")
BASE_ROLL_RPS = (1.3, 2.61)




PATH_NOISE_FT = 0.0005   # the fused c.g. path's sigma per axis (measured 0.0003 ft and more)
# WORLD.md: a body may depart from the table by up to these fractions
OFF_TABLE = {"CD": 0.06, "CLalpha": 0.30, "Cmalpha": 0.10}


def hidden_effect_drop(effect: str, size_frac: float, seed: int,
                       noise_deg: float = 0.07, off_table: bool = False
                       ) -> tuple[DiagnosisInput, dict]:
    """A measurement-level drop carrying `effect` at the fraction `size_frac` (0: the low
    end, 1: the high end) of its WORLD.md size range, every other parameter drawn from
    `seed`: model, roll rate, C_dyn, release tilt, the release's transverse rate (up to
    `RELEASE_RATE_MAX`), the effect's azimuths and frequency; with `off_table` the body's
    C_D, C_Lα and C_mα too, each within WORLD.md's departure from the table (`OFF_TABLE`).
    For tests and benchmarks: returns the input (all the diagnosis may see) and the truth."""
    return hidden_effects_drop((effect,), (size_frac,), seed, noise_deg, off_table)


def hidden_effects_drop(effects: tuple[str, ...], size_fracs: tuple[float, ...], seed: int,
                        noise_deg: float = 0.07, off_table: bool = False
                        ) -> tuple[DiagnosisInput, dict]:
    """As `hidden_effect_drop`, with one or two effects at once (WORLD.md: a drop hides
    none, one or two). The truth's ``sim`` is the simulator's parameters of the drop."""
    from annulus.physics.effects import EFFECTS, apply_effect
    from annulus.world.registry import model as lookup_model

    rng = np.random.default_rng(seed)
    m = lookup_model(BASE_MODELS[int(rng.integers(len(BASE_MODELS)))])
    p = BASE_ROLL_RPS[int(rng.integers(len(BASE_ROLL_RPS)))]
    sp = SimParams(m, p, float(rng.uniform(-0.15, -0.05)), alpha0_deg=float(rng.uniform(3, 6)),
                   phase0_deg=float(rng.uniform(0, 360)))
    render, allp, sims = {}, {}, []
    for effect, size_frac in zip(effects, size_fracs):
        if effect == "none":
            continue
        e = EFFECTS[effect]
        params = {}
        for k, par in e.params.items():
            if par.size:
                params[k] = par.lo + size_frac * (par.hi - par.lo)
            elif k == "camera_index":
                params[k] = float(rng.integers(4))
            else:
                params[k] = float(rng.uniform(par.lo, par.hi))
        allp[effect] = params
        if effect == "light_offset":
            render.update(light_offset_in=params["offset_in"], light_az_deg=params["az_deg"])
        elif effect == "camera_pose_error":
            render.update(pose_error_deg=params["deg"], pose_az_deg=params["az_deg"],
                          pose_camera=int(params["camera_index"]))
        elif e.kind == "sim":
            sims.append((effect, params))
    noise_seed = int(rng.integers(2**31))
    rate = float(rng.uniform(0.0, RELEASE_RATE_MAX))
    sp = replace(sp, cone_deg=release_cone_deg(m, p, rate),
                 cone_az_deg=float(rng.uniform(0, 360)))
    if off_table:   # drawn last: the drop is otherwise the one on the table of this seed
        sp = replace(sp, **{k: getattr(m, k) * (1 + float(rng.uniform(-f, f)))
                            for k, f in OFF_TABLE.items()})
    # nonlinear_damping sets c2 from the drop's own coefficients: apply it last
    for effect, params in sorted(sims, key=lambda x: x[0] == "nonlinear_damping"):
        sp = apply_effect(sp, effect, params)
    inp = synthetic_input(sp, seed=noise_seed, noise_deg=noise_deg,
                          path_noise_ft=PATH_NOISE_FT, **render)
    named = [e for e in effects if e != "none"]
    truth = {"effect": named[0] if named else "none", "effects": named or ["none"],
             "params": allp[named[0]] if named else {}, "all_params": allp, "model": m.id,
             "p_rps": p, "Cdyn": sp.Cdyn, "noise_deg": noise_deg,
             "release_rate_rad_s": rate, "sim": sp,
             "aero": {k: sp.coeff(k) for k in OFF_TABLE}}
    return inp, truth
