"""Hand-built datasets that follow the grainlab schema (dem_core.output.SCHEMA names, units and
attributes), for the analysis tests: their energies, forces and shear curves are known exactly.

``energy_dataset``: a ledger with chosen state, dissipation and work terms and an injected
closure residual. ``shear_dataset``: a three-phase shear-box run (deposition, consolidation,
shear) with the SHEAR_TIME series, the ten Formula-5 terms, ten walls, frames whose particle
dissipation is concentrated around the shear plane, and frame contacts.
"""
import json

import numpy as np
import xarray as xr

from dem_core.ledger import KIND, PARTICLE_DISSIPATION
from dem_core.output import SCHEMA
from dem_core.scenes.shear_names import FORMULA5_LOWER, FORMULA5_UPPER, PHASES, SHEAR_TIME


def _var(name, data, dims=None):
    dims_s, units, long_name, _dtype = SCHEMA[name]
    return (dims or dims_s, np.asarray(data), {"units": units, "long_name": long_name})


def residual_of(t):
    """The residual injected into ``energy_dataset`` [J]."""
    return 2.0e-7 * t ** 2 + 1.0e-8 * np.sin(40.0 * t)


def energy_dataset(n=201, t_end=0.5, phases=(("settle", 0.2), ("load", 1.0)), consistent=True):
    """Time-only dataset with analytic terms; W = dE + D + residual_of(t) by construction."""
    t = np.linspace(0.0, t_end, n)
    state = {"kinetic_translational": 1e-3 * np.sin(3 * t) ** 2, "kinetic_rotational": 2e-4 * t ** 2,
             "potential_gravity": 5e-2 - 1e-2 * t, "elastic_normal": 3e-4 * (1 - np.exp(-5 * t)) + 1e-5,
             "elastic_tangential": 4e-5 * t}
    diss = {"dissipated_normal_damping": 2e-3 * t, "dissipated_tangential_damping": 5e-4 * t ** 1.5,
            "dissipated_sliding_friction": 8e-3 * t ** 2, "tangential_spring_residue": -1e-6 * t,
            "dissipated_rolling_friction": 6e-4 * t}
    d_state = sum(v - v[0] for v in state.values())
    d_diss = sum(v - v[0] for v in diss.values())
    extra = 3e-4 * t  # a term no list knows: found by its energy_kind attribute
    work = d_state + d_diss + extra + residual_of(t) - residual_of(t[0])
    ds = xr.Dataset(coords={"time": _var("time", t)})
    for name, v in {**state, **diss, "work_boundary": work}.items():
        ds[f"energy_{name}"] = _var(f"energy_{name}", v)
        ds[f"energy_{name}"].attrs["energy_kind"] = KIND[name]
    ds["energy_dissipated_global_damping"] = ("time", extra, {"units": "J", "long_name": "global damping",
                                                              "energy_kind": "dissipation"})
    ds["energy_decoy"] = ("time", np.ones(n), {"units": "J", "long_name": "not a ledger term"})
    stored = residual_of(t) - residual_of(t[0])
    if not consistent:
        stored = stored + 1e-6 * t
    ds["closure_residual"] = _var("closure_residual", stored)
    ph = np.zeros(n, np.int32)
    names = [p for p, _ in phases]
    for k, (_p, t0) in enumerate(phases[1:], start=1):
        ph[t >= t0 * t_end] = k
    ds["phase"] = _var("phase", ph)
    ds["wall_work"] = (("time", "wall"), np.stack([0.75 * work, 0.25 * work], axis=1), {"units": "J"})
    ds.attrs.update({"title": "synthetic ledger", "phase_names": json.dumps(names),
                     "wall_names": json.dumps(["left", "right"]), "n_particle": 0})
    return ds


# ------------------------------------------------------------------ shear box
L, W, H = 0.012, 0.012, 0.010          # box [m]
R = 0.0005                              # particle radius [m]
SIGMA_N = 50e3                          # normal stress [Pa]
TAU_PEAK, TAU_RES, GAMMA_PEAK = 30e3, 20e3, 0.04
DILATANCY = 0.25                        # d eps_v / d gamma after the initial contraction
U_MAX = 1.5e-3                          # [m]
Z_BAND = 0.005                          # shear plane [m]


def tau_of(gamma):
    rise = TAU_PEAK * gamma / GAMMA_PEAK
    fall = TAU_RES + (TAU_PEAK - TAU_RES) * np.exp(-(gamma - GAMMA_PEAK) / 0.02)
    return np.where(gamma <= GAMMA_PEAK, rise, fall)


def eps_of(gamma):
    g0 = 0.01
    return np.where(gamma <= g0, -0.05 * gamma, -0.05 * g0 + DILATANCY * (gamma - g0))


def shear_dataset(n_dep=60, n_con=40, n_shear=200, frames=(0, 99, 160, 240, 299)):
    walls = {}
    for entry in list(FORMULA5_UPPER.values()) + list(FORMULA5_LOWER.values()):
        for w in ((entry[0],) if isinstance(entry[0], str) else entry[0]):
            walls.setdefault(w, len(walls))
    names = list(walls)
    nw = len(names)
    n = n_dep + n_con + n_shear
    t = np.linspace(0.0, 0.3, n)
    ph = np.repeat(np.arange(3, dtype=np.int32), [n_dep, n_con, n_shear])
    t_shear0 = t[n_dep + n_con]
    A0, H0 = L * W, H
    u = np.where(ph == 2, (t - t_shear0) / (t[-1] - t_shear0) * U_MAX, np.nan)
    gamma = u / H0
    tau = tau_of(np.nan_to_num(gamma))
    eps = eps_of(np.nan_to_num(gamma))
    F_sb = tau * A0
    F_st = F_sb * 1.02
    N = SIGMA_N * A0 * np.ones(n)
    series = {"shear_displacement": u, "shear_strain": gamma, "shear_stress": tau, "shear_stress_upper": F_st / A0,
              "shear_force_upper": F_st, "shear_force_lower": F_sb, "normal_force": N, "normal_stress": N / A0,
              "stress_ratio": tau / SIGMA_N, "cap_displacement": eps * H0, "vertical_strain": eps,
              "sample_height": H0 * (1 + eps), "inertial_number": np.full(n, 2e-4),
              "momentum_rate_x": F_st - F_sb, "escaped_particles": np.zeros(n)}
    parts_up = {"F_ntl": None, "F_ntr": 0.10, "F_tt": 0.05, "F_ttf": 0.02, "F_ttr": 0.02}
    parts_lo = {"F_nbr": None, "F_nbl": 0.08, "F_tb": 0.04, "F_tbf": 0.01, "F_tbr": 0.01}
    for parts, total, table in ((parts_up, F_st, FORMULA5_UPPER), (parts_lo, F_sb, FORMULA5_LOWER)):
        first = next(iter(parts))
        assert table[first][-1] == +1
        acc = np.zeros(n)
        for k, frac in parts.items():
            if frac is not None:
                series[f"formula5_{k}"] = frac * total
                acc += table[k][-1] * frac * total
        series[f"formula5_{first}"] = total - acc   # sum of sign * term = total
    for k in series:
        if k.startswith("formula5_") or k in ("shear_stress", "shear_force_upper", "shear_force_lower",
                                              "shear_stress_upper", "stress_ratio", "cap_displacement",
                                              "vertical_strain", "momentum_rate_x"):
            series[k] = np.where(ph == 2, series[k], np.nan)
    ds = xr.Dataset(coords={"time": _var("time", t)})
    for k, v in series.items():
        dims, units, long_name = SHEAR_TIME[k]
        ds[k] = ("time", v, {"units": units, "long_name": long_name})
    ds["phase"] = _var("phase", ph)
    ds["step"] = _var("step", np.arange(n) * 10)

    # walls: the force the particles exert on each wall (= - force of the wall on the particles)
    fwall = np.zeros((n, nw, 3))
    fwall[:, walls["upper_left"], 0] = -np.nan_to_num(F_st)
    fwall[:, walls["lower_right"], 0] = np.nan_to_num(F_sb)
    fwall[:, walls["top"], 2] = N
    fwall[:, walls["bottom"], 2] = -N
    vel = np.zeros((n, nw, 3))
    v_shear = U_MAX / (t[-1] - t_shear0)
    for w in ("upper_left", "upper_right", "upper_front", "upper_rear"):
        vel[ph == 2, walls[w], 0] = v_shear
    vel[ph == 2, walls["top"], 0] = v_shear
    wpos = np.zeros((n, nw, 3))
    power = (-fwall * vel).sum(axis=2)
    wwork = np.concatenate([np.zeros((1, nw)), np.cumsum(0.5 * (power[1:] + power[:-1]) * np.diff(t)[:, None], axis=0)])
    ds["wall_force"] = _var("wall_force", fwall)
    ds["wall_force_normal"] = _var("wall_force_normal", fwall * 0.8)
    ds["wall_force_tangential"] = _var("wall_force_tangential", fwall * 0.2)
    ds["wall_velocity"] = _var("wall_velocity", vel)
    ds["wall_position"] = _var("wall_position", wpos)
    ds["wall_work"] = _var("wall_work", wwork)
    Wb = wwork.sum(axis=1)

    # ledger: state terms + dissipation, with friction closing the balance exactly
    s = np.clip((t - t_shear0) / (t[-1] - t_shear0), 0, None)
    state = {"kinetic_translational": 1e-6 * (1 + np.sin(9 * t) ** 2), "kinetic_rotational": 2e-7 * np.ones(n),
             "potential_gravity": 1e-3 - 1e-5 * t, "elastic_normal": 4e-6 * (1 + 0.2 * s),
             "elastic_tangential": 1e-7 * (1 + s)}
    d_state = sum(v - v[0] for v in state.values())
    diss = {"dissipated_normal_damping": 1e-6 * t / t[-1] + 0.05 * Wb, "dissipated_tangential_damping": 0.02 * Wb,
            "tangential_spring_residue": 1e-4 * Wb, "dissipated_rolling_friction": 0.1 * Wb}
    diss["dissipated_sliding_friction"] = Wb - d_state - sum(diss.values())
    for k, v in {**state, **diss, "work_boundary": Wb}.items():
        ds[f"energy_{k}"] = _var(f"energy_{k}", v)
        ds[f"energy_{k}"].attrs["energy_kind"] = KIND[k]
    ds["closure_residual"] = _var("closure_residual", np.zeros(n))

    # static particle data and frames
    g = np.arange(R, L, 2 * R)
    gz = np.arange(R, H, 2 * R)
    X, Y, Z = np.meshgrid(g, g[:4], gz, indexing="ij")
    pos0 = np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1)
    npart = pos0.shape[0]
    rho = 2500.0
    mass = rho * 4 / 3 * np.pi * R ** 3 * np.ones(npart)
    ds["radius"] = _var("radius", np.full(npart, R))
    ds["mass"] = _var("mass", mass)
    ds["material"] = _var("material", np.zeros(npart, np.int32))
    normals = np.zeros((nw, 3))
    ax1, ax2 = np.zeros((nw, 3)), np.zeros((nw, 3))
    ax1[:, 0], ax2[:, 1] = 1.0, 1.0
    normals[:, 2] = 1.0
    centres = np.array([[L / 2, W / 2, 0.0]] * nw)
    ds["wall_normal"] = _var("wall_normal", normals)
    ds["wall_axis1"] = _var("wall_axis1", ax1)
    ds["wall_axis2"] = _var("wall_axis2", ax2)
    ds["wall_half_extents"] = _var("wall_half_extents", np.full((nw, 2), L / 2))
    fk = np.asarray(frames)
    nf = fk.size
    ds["frame_time"] = _var("frame_time", t[fk])
    ds["frame_step"] = _var("frame_step", fk * 10)
    ds["frame_phase"] = _var("frame_phase", ph[fk])
    pos = np.repeat(pos0[None], nf, axis=0)
    shift = np.nan_to_num(u[fk])
    pos[:, :, 0] += np.where(pos0[:, 2] > Z_BAND, 1.0, 0.0)[None] * shift[:, None]
    ds["position"] = _var("position", pos)
    vel_p = np.zeros_like(pos)
    vel_p[:, :, 0] = np.where(pos0[:, 2] > Z_BAND, v_shear, 0.0)[None] * (ph[fk] == 2)[:, None]
    ds["velocity"] = _var("velocity", vel_p)
    ds["spin"] = _var("spin", np.zeros_like(pos))
    ds["particle_kinetic_energy"] = _var("particle_kinetic_energy", 0.5 * mass[None] * (vel_p ** 2).sum(axis=2))
    frame_wall = np.repeat(centres[None], nf, axis=0)
    ds["frame_wall_position"] = _var("frame_wall_position", frame_wall)
    weight = np.exp(-((pos0[:, 2] - Z_BAND) / (1.5 * R)) ** 2) + 1e-3
    weight /= weight.sum()
    for term in PARTICLE_DISSIPATION:
        vals = np.asarray(ds[f"energy_{term}"].values)[fk]
        ds[f"particle_{term}"] = _var(f"particle_{term}", vals[:, None] * weight[None])
    # contacts: lattice neighbours (distance 2R, so overlap 0 geometrically; forces by hand)
    d = np.linalg.norm(pos0[:, None] - pos0[None], axis=2)
    ii, jj = np.nonzero(np.triu(d < 2.01 * R, 1))
    bottom = np.flatnonzero(pos0[:, 2] < 1.5 * R)
    ci, cj, cfn, cft, cpt, cov, csl, cel, counts = [], [], [], [], [], [], [], [], []
    for m, k in enumerate(fk):
        p = pos[m]
        nvec = (p[ii] - p[jj]) / np.linalg.norm(p[ii] - p[jj], axis=1)[:, None]
        mag = 0.01 * (1.0 + (p[ii, 2] < Z_BAND)) * (1 + m)
        i_all = np.concatenate([ii, bottom])
        j_all = np.concatenate([jj, npart + walls["bottom"] + 0 * bottom])
        n_all = np.concatenate([nvec, np.tile([0.0, 0.0, 1.0], (bottom.size, 1))])
        f_all = np.concatenate([mag, np.full(bottom.size, 0.05)])
        pt = np.concatenate([0.5 * (p[ii] + p[jj]), p[bottom] - [0, 0, R]])
        ci.append(i_all); cj.append(j_all); cfn.append(n_all * f_all[:, None])
        cft.append(0.1 * np.cross(n_all, [0.0, 1.0, 0.0]) * f_all[:, None]); cpt.append(pt)
        cov.append(np.full(i_all.size, 1e-7)); csl.append((np.arange(i_all.size) % 7 == 0).astype(np.int8))
        cel.append(np.full(i_all.size, 1e-9)); counts.append(i_all.size)
    ds["contact_count"] = _var("contact_count", np.asarray(counts, np.int32))
    ds["contact_count"].attrs["sample_dimension"] = "contact"
    ds["contact_i"] = _var("contact_i", np.concatenate(ci).astype(np.int32))
    ds["contact_j"] = _var("contact_j", np.concatenate(cj).astype(np.int32))
    ds["contact_force_normal"] = _var("contact_force_normal", np.concatenate(cfn))
    ds["contact_force_tangential"] = _var("contact_force_tangential", np.concatenate(cft))
    ds["contact_point"] = _var("contact_point", np.concatenate(cpt))
    ds["contact_overlap"] = _var("contact_overlap", np.concatenate(cov))
    ds["contact_sliding"] = _var("contact_sliding", np.concatenate(csl))
    ds["contact_elastic_energy"] = _var("contact_elastic_energy", np.concatenate(cel))
    el = np.zeros((nf, npart))
    for m in range(nf):
        np.add.at(el[m], ii, 0.5 * np.asarray(ds["energy_elastic_normal"].values)[fk[m]] / ii.size)
        np.add.at(el[m], jj, 0.5 * np.asarray(ds["energy_elastic_normal"].values)[fk[m]] / ii.size)
    ds["particle_elastic_energy"] = _var("particle_elastic_energy", el)
    ds.attrs.update({
        "Conventions": "CF-1.10", "title": "synthetic shear box", "source": "grainlab test",
        "contact_model": "normal=hertz damping=viscous tangential=mindlin rolling=constant_torque",
        "tangential_model": "mindlin", "dt": 1e-6, "courant": 0.1,
        "time_step_definition": "dt = C * min_i T_R,i", "phase_names": json.dumps(list(PHASES)),
        "wall_names": json.dumps(names), "n_particle": npart, "run_status": "complete",
        "box_length": L, "box_width": W, "box_height": H, "shear_plane_height": Z_BAND, "area_A0": A0,
        "sample_height_H0": H0, "normal_stress_target": SIGMA_N, "shear_speed": v_shear,
        "target_displacement": U_MAX, "shear_start_time": t_shear0, "mean_diameter": 2 * R})
    return ds
