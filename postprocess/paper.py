"""Against the paper: each figure or claim of the source paper beside grainlab's own number.

The paper (Roubtsova, Chekired et al., SiGran) states its findings in words and figures, with
few numbers, so each claim is checked by the quantity it speaks about, measured on a run:

- ``run_claims(ds, emaps=None)``: one shear run (Fig. 3 and 5-10 of the mono-disperse test; the
  same claims hold for each case of the poly-disperse study);
- ``sweep_claims(friction, values)``: a friction study (Fig. 12 and 13), from the per-case
  values at the end of shearing;
- ``to_markdown(claims)``: the table of a report's "Against the paper" section.

Each ``Claim`` holds the figure, what the paper says, grainlab's figure, a verdict
("agrees", "differs", or "no number to compare" where the paper gives a figure without data)
and why. The thresholds are stated in each claim's text; they say what "almost identical" or
"follows" is taken to mean, and are not tuned to make a run pass.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dem_core.ledger import D_F, D_N, D_R, D_T, E_KR, E_P, variable
import energy
from energy._io import open_dataset

from . import shear as _shear

AGREES, DIFFERS, NO_NUMBER = "agrees", "differs", "no number to compare"


@dataclass
class Claim:
    figure: str
    paper: str
    grainlab: str
    verdict: str
    why: str = ""


def to_markdown(claims) -> str:
    lines = ["| paper | the paper says | grainlab | verdict | why |", "|---|---|---|---|---|"]
    for c in claims:
        cells = [c.figure, c.paper, c.grainlab, f"**{c.verdict}**", c.why]
        lines.append("| " + " | ".join(str(x).replace("|", "/") for x in cells) + " |")
    return "\n".join(lines)


def _corr(a, b):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    ok = np.isfinite(a) & np.isfinite(b)
    if ok.sum() < 3 or np.ptp(a[ok]) == 0 or np.ptp(b[ok]) == 0:
        return float("nan")
    return float(np.corrcoef(a[ok], b[ok])[0, 1])


def run_claims(ds, emaps=None) -> list:
    """The paper's claims about one shear test, checked on ``ds`` (a dataset that reached its
    shear phase); ``emaps``: the energy maps of a shear frame (``energy.maps(..., phase="shear")``),
    for the shear-band claims."""
    from . import forces as _forces

    ds = open_dataset(ds)
    resp = _shear.shear_response(ds)
    v, c = resp.values, resp.curve
    t_shear = c["time"].values
    bal = energy.balance(ds, "shear")
    s = bal.summary
    W, D = float(s["work"]), float(s["dissipation"])
    tr = energy.terms(ds, "shear")
    t_tr = tr["time"].values

    def at_shear(series):
        return np.interp(t_shear, t_tr, np.asarray(series, dtype=float))

    out = []
    ev = v.get("epsilon_v_final", float("nan"))
    out.append(Claim(
        "Fig. 3", "tau = force on the fixed (lower) section / original area; gamma = u / H0; "
                  "eps_v = vertical displacement of the upper half / H0",
        f"peak tau/sigma_n = {v.get('stress_ratio_peak', float('nan')):.3f} at gamma = {v['gamma_at_peak']:.2%}; "
        f"eps_v at the end {ev:+.2%}", AGREES,
        "the same definitions (tau = F_sb / A0); the paper's curves are figures without data: "
        "`grainlab report --compare FILE.csv` overlays a measured curve"))
    if "F_st" in c and "F_sb" in c:
        fst, fsb = c["F_st"].values, c["F_sb"].values
        peak = float(np.nanmax(np.abs(fsb))) or 1.0
        dev = float(np.nanpercentile(np.abs(fst - fsb), 95)) / peak
        out.append(Claim(
            "Fig. 6", "the shear forces of the upper and lower halves (Formula 5) are almost identical",
            f"abs(F_st - F_sb) within {dev:.1%} of the peak force in 95 % of the shear samples",
            AGREES if dev <= 0.05 else DIFFERS, "taken as agreeing within 5 % of the peak"))
        f5 = _shear.formula5_terms(ds)
        idx = _shear.shear_samples(ds)
        fric = _forces.formula5_from_walls(ds, part="tangential")
        if fric is not None:
            mean_sb = float(np.nanmean(fsb)) or 1.0
            diff = float(np.nanmean(fst - fsb)) / mean_sb
            up, lo = (float(np.nanmean(np.abs(fric[k][idx]))) / abs(mean_sb) for k in ("F_st", "F_sb"))
            drive = (f"; the pushing wall alone, F_ntl = {float(np.nanmean(f5['F_ntl'].values[idx])) / mean_sb:.2f} "
                     "F_sb (it also carries the lateral pressure that the far wall balances)" if "F_ntl" in f5 else "")
            differs = abs(diff) > 0.02
            out.append(Claim(
                "Fig. 6", "the force that moves the upper half differs from the force that holds the lower half, "
                          "by the friction between the particles and the box",
                f"mean over the shear: F_st - F_sb = {diff:+.1%} of F_sb; the box walls' friction is {up:.1%} of F_sb "
                f"in F_st and {lo:.1%} in F_sb{drive}", AGREES if differs else DIFFERS,
                "the halves differ by more than 2 %" if differs else
                ("each half's sum (Formula 5) holds every wall's force, box friction included, so the force on the "
                 "upper box as a whole equals the force that holds the lower box but for the particles' momentum "
                 "rate; the box friction is inside each sum, and the two differ only where a sum leaves it out"
                 + ("" if up + lo else "; this scene has no wall friction"))))
    rel = float(s["residual_relative"])
    out.append(Claim("Fig. 7", "the total work of all forces equals the energy variation",
                     f"max abs(R) = {rel:.2e} of the energy exchanged over the shear",
                     AGREES if rel <= 1e-3 else DIFFERS, "closure within 1e-3"))
    if "wall_force_normal" in ds and W != 0:
        split = energy.boundary_work_split(ds, "shear")
        wn = float(split["normal"].values[-1].sum())
        wt = float(split["tangential"].values[-1].sum())
        out.append(Claim("Fig. 7", "the normal forces applied to move the half box contribute to the total work",
                         f"normal wall forces {wn / (wn + wt):.1%} of the boundary work, friction {wt / (wn + wt):.1%} "
                         "(sampled forces)" if wn + wt else "no work", NO_NUMBER,
                         "the paper draws the contribution without a number"))
    if W > 0:
        friction_terms = [D_F]
        if str(ds.attrs.get("tangential_model", "")) == "coulomb":
            friction_terms.append(D_T)      # the regularised law's sub-cap friction
        friction = sum(float(tr[t].values[-1]) for t in friction_terms if t in tr)
        cs = energy.contact_split(ds, "shear")
        walls = sum(float(cs[f"{t}_walls"].values[-1]) for t in friction_terms
                    if cs is not None and f"{t}_walls" in cs)
        where = (f" ({walls / friction:.1%} of it on the walls)" if cs is not None and friction else "")
        out.append(Claim("Fig. 8", "the work of the external forces is mainly dissipated by inter-particle and "
                                   "particle-wall friction",
                         f"friction dissipates {friction / W:.1%} of the boundary work{where}",
                         AGREES if friction / W > 0.5 else DIFFERS, "'mainly': more than half"))
        dstate = float(s["state_change"])
        out.append(Claim("Fig. 8b, c", "the other energies are small beside it (their own scales)",
                         f"change of kinetic + elastic + potential energy {abs(dstate) / W:.1%} of the work; "
                         f"normal damping {float(tr[D_N].values[-1]) / W:.1%}",
                         AGREES if abs(dstate) / W < 0.1 else DIFFERS, "'small': below 10 % of the work"))
    elastic = sum(np.asarray(tr[t].values, dtype=float) for t in energy.term_names(ds, "state") if t.startswith("elastic"))
    r_el = _corr(at_shear(elastic), c["tau"].values)
    out.append(Claim("Fig. 13", "the change in elastic energy follows the shear stress curve",
                     f"correlation of the elastic energy with tau over the shear: r = {r_el:.2f}",
                     AGREES if r_el >= 0.7 else DIFFERS, "'follows': r >= 0.7"))
    if E_P in tr and "h" in c:
        r_p = _corr(at_shear(tr[E_P].values), c["h"].values)
        dp = float(tr[E_P].values[-1])
        out.append(Claim("Fig. 13j", "the potential energy varies little and follows the vertical position of the top",
                         f"correlation with the cap displacement r = {r_p:.2f}; change {abs(dp) / W:.2%} of the work"
                         if W else f"r = {r_p:.2f}",
                         AGREES if r_p >= 0.9 else DIFFERS, "'follows': r >= 0.9"))
    if emaps is not None and emaps.band is not None and "shear_plane_height" in ds.attrs:
        b, plane = emaps.band, float(ds.attrs["shear_plane_height"])
        inside = b.z_low <= plane <= b.z_high
        out.append(Claim("Fig. 9, 14", "the dissipation is at its maximum along the shear surface",
                         f"half of the dissipation in z = {b.z_low * 1e3:.1f} to {b.z_high * 1e3:.1f} mm "
                         f"({b.concentration:.2f} times the uniform density); shear plane at {plane * 1e3:.1f} mm",
                         AGREES if inside else DIFFERS, "the band must hold the shear plane"))
        u_map = _frame_displacement(ds, emaps.frame)
        out.append(Claim("Fig. 9, 10", "energies and forces among the particles at u = 2.5 mm",
                         f"maps at u = {u_map * 1e3:.2f} mm",
                         AGREES if abs(u_map - 2.5e-3) <= 5e-5 else DIFFERS,
                         "the frame nearest 2.5 mm" if abs(u_map - 2.5e-3) <= 5e-5 else
                         "the run has no frame at 2.5 mm: its last shear frame"))
    if "courant" in ds.attrs and "courant_paper" in ds.attrs:
        cp = float(ds.attrs["courant_paper"])
        out.append(Claim("Formula 4", "Courant numbers 1.0 and 0.1, dt <= C min sqrt(m / Kn)",
                         f"C = {cp:.3g} in the paper's definition ({float(ds.attrs['courant']):.3g} of the Rayleigh time)",
                         AGREES if any(abs(cp - x) <= 0.01 * x for x in (1.0, 0.1)) else NO_NUMBER,
                         "one of the paper's two values" if any(abs(cp - x) <= 0.01 * x for x in (1.0, 0.1)) else
                         "another time step than the paper's two"))
    return out


def _frame_displacement(ds, k):
    u = np.nan_to_num(np.asarray(ds["shear_displacement"].values, dtype=float))
    return float(np.interp(float(ds["frame_time"].values[k]), np.asarray(ds["time"].values, dtype=float), u))


def trend(x, y):
    """'grows', 'falls', 'constant', 'not monotonic (k of n steps up)' or '-' (fewer than two
    points) for y against increasing numeric x (the sweep report's trend column)."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 2:
        return "-"
    o = np.argsort(x[ok])
    d = np.diff(y[ok][o])
    if np.all(d == 0):
        return "constant"
    if np.all(d > 0):
        return "grows"
    if np.all(d < 0):
        return "falls"
    up = int((d > 0).sum())
    return f"not monotonic ({up} of {d.size} steps up)"


def _trend(x, y):
    """The trend of a claim: 'grows', 'falls', 'not monotonic' or None (fewer than two points)."""
    t = trend(x, y)
    return None if t == "-" else ("not monotonic" if t.startswith("not") or t == "constant" else t)


def sweep_claims(friction, values: dict) -> list:
    """The paper's claims about its friction study (Fig. 12, 13) checked on a sweep: ``friction``
    the inter-particle friction coefficient of each case, ``values`` {name: per-case value at
    the end of shearing} with the names ``stress_ratio_peak``, ``shear_dissipation`` and
    ``energy_<term>`` (what ``postprocess.sweep_report`` combines)."""
    mu = np.asarray(friction, dtype=float)
    out = []

    def row(figure, paper, key, label, grows=True):
        if key not in values:
            return
        y = np.asarray(values[key], dtype=float)
        trend = _trend(mu, y)
        if trend is None:
            return
        o = np.argsort(mu)
        text = f"{label}: " + ", ".join(f"{y[k]:.3g} (mu {mu[k]:g})" for k in o)
        want = "grows" if grows else "falls"
        out.append(Claim(figure, paper, f"{text}: {trend}", AGREES if trend == want else DIFFERS,
                         f"the paper's trend is that it {want} with mu"))

    row("Fig. 12", "the shear stress grows with the inter-particle friction", "stress_ratio_peak", "peak tau/sigma_n")
    if "stress_ratio_peak" in values and np.isfinite(values["stress_ratio_peak"]).sum() >= 3:
        o = np.argsort(mu)
        y = np.asarray(values["stress_ratio_peak"], dtype=float)[o]
        slope = np.diff(y) / np.diff(mu[o])
        concave = bool(np.all(np.diff(slope) < 0))
        out.append(Claim("Fig. 12", "the influence of friction is larger at low coefficients",
                         "d(peak tau/sigma_n)/d mu: " + ", ".join(f"{x:.3g}" for x in slope),
                         AGREES if concave else DIFFERS, "the slope must fall from each interval to the next"))
    row("Fig. 13", "the energy dissipated during shear grows with the friction coefficient", "shear_dissipation",
        "total dissipation D [J]")
    row("Fig. 13e", "more energy dissipates by friction as mu grows", variable(D_F),
        "sliding friction D_f [J]")
    row("Fig. 13h", "rolling prevails at high friction: more rolling-friction dissipation",
        variable(D_R), "rolling friction D_r [J]")
    row("Fig. 13b", "rolling motion prevails over sliding for high friction coefficients", variable(E_KR),
        "change of rotational kinetic energy [J]")
    return out


#: what "independent of C" is taken to mean for a single sample: the peak and the mean curve of
#: tau/sigma_n at C = 1.0 and 0.1 within 5 % of the peak
COURANT_SAME = 0.05


def courant_measures(cases) -> dict:
    """Per tangential model, how its results move between its coarsest and finest Courant
    number: ``cases`` a list of dicts {model, courant, ratio (tau/sigma_n on a common shear
    displacement grid), ev (vertical strain on it), peak, residual, ev_final}. Returns {model:
    {coarse, fine, peak_change (relative), residual_change (relative), curve_change (mean over
    the grid of |d tau/sigma_n| / fine peak), ev_change (final vertical strain, absolute)}}."""
    out = {}
    for model in dict.fromkeys(c["model"] for c in cases):
        mine = sorted((c for c in cases if c["model"] == model), key=lambda c: c["courant"])
        if len(mine) < 2:
            continue
        fine, coarse = mine[0], mine[-1]
        d = np.abs(np.asarray(coarse["ratio"], dtype=float) - np.asarray(fine["ratio"], dtype=float))
        peak = float(fine["peak"])
        out[model] = {"coarse": coarse["courant"], "fine": fine["courant"],
                      "peak_change": abs(coarse["peak"] - peak) / peak,
                      "residual_change": abs(coarse["residual"] - fine["residual"]) / abs(fine["residual"]),
                      "curve_change": float(np.nanmean(d)) / peak if np.isfinite(d).any() else float("nan"),
                      "ev_change": abs(coarse["ev_final"] - fine["ev_final"])}
    return out


def courant_claims(cases) -> list:
    """The paper's claim about its Courant study (section 4.1, Formula 4) checked on a sweep of
    ``model.tangential`` x ``simulation.courant``: Mindlin-Deresiewicz independent of the number
    of steps per contact, the Coulomb-only law dependent on it (``courant_measures``)."""
    m = courant_measures(cases)
    out = []

    def text(model):
        x = m[model]
        return (f"{model}, C = {x['coarse']:g} against {x['fine']:g}: peak tau/sigma_n moves by "
                f"{x['peak_change']:.1%}, the residual by {x['residual_change']:.1%}, the curve by "
                f"{x['curve_change']:.1%} of the peak on average, the final eps_v by {x['ev_change']:.4f}")

    if "mindlin" in m:
        x = m["mindlin"]
        same = x["peak_change"] <= COURANT_SAME and x["curve_change"] <= COURANT_SAME
        out.append(Claim("section 4.1", "the results of the Mindlin-Deresiewicz model are independent of the "
                         "number of iterations during a contact (C = 1.0 and 0.1)", text("mindlin"),
                         AGREES if same else DIFFERS,
                         f"independent: the peak and the mean curve within {COURANT_SAME:.0%} of the peak; one "
                         "sample each, so this includes the divergence of runs that differ only in dt"))
    coulomb = next((k for k in ("coulomb_paper", "coulomb") if k in m), None)
    if coulomb is not None:
        x = m[coulomb]
        floor = m["mindlin"]["curve_change"] if "mindlin" in m else 0.0
        dep = x["curve_change"] > max(2.0 * floor, COURANT_SAME) or x["peak_change"] > COURANT_SAME
        out.append(Claim("section 4.1", "the Coulomb-only law depends on the number of iterations during a contact",
                         text(coulomb), AGREES if dep else DIFFERS,
                         f"dependent: the peak moves by more than {COURANT_SAME:.0%}, or the mean curve by more than "
                         f"{COURANT_SAME:.0%} and twice Mindlin's ({floor:.1%}, the floor a single sample gives)"))
    return out


__all__ = ["Claim", "courant_claims", "courant_measures", "run_claims", "sweep_claims", "to_markdown", "AGREES", "DIFFERS", "NO_NUMBER"]
