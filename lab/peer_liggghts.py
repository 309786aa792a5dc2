"""``grainlab bench --peer liggghts``: the same benchmark state on LIGGGHTS, in the same run.

``write_deck`` turns a benchmark state (``lab.bench.load_state``) into a LIGGGHTS 3.x input
deck with the benchmark's law, and ``run_peer`` times both engines alternately: per round,
LIGGGHTS serial, grainlab on 1 thread (ledger on, then off), LIGGGHTS on 2 MPI ranks, grainlab
on 2 threads (ledger on, then off), every run from the same state for the same number of steps.
Speeds are particle-steps per second of the time-stepping loop alone (LIGGGHTS' "Loop time",
grainlab's ``Simulation.advance``); the medians over rounds and their ratios are reported.

The law, matched term by term (LIGGGHTS ``pair gran model hertz tangential history``):

* Hertz normal spring Kn = 4/3 E* sqrt(R* delta) and Mindlin tangential spring
  Kt = 8 G* sqrt(R* delta) with E* and G* from the same E and nu (E = 2 G (1 + nu));
* normal dashpot: LIGGGHTS writes gamma_n = 2 sqrt(5/6) |beta| sqrt(2 E* sqrt(R* delta) m*) with
  beta = ln e / sqrt(ln^2 e + pi^2); grainlab writes Cn = Dn sqrt(6 m* E* sqrt(R* delta)) with Dn
  from the exact (clamped) restitution curve. The deck's coefficientRestitution is the e_L that
  makes the two coefficients equal, sqrt(10/9) |beta(e_L)| = Dn, so both dashpots are one force;
* no tangential dashpot (``tangential_damping off``; grainlab's default Dt = 0), Coulomb cap
  mu = 0.096 on spheres and walls, no rolling friction, no cohesion;
* six planar walls of the same material at the box faces (``fix wall/gran ... primitive``);
* gravity, dt, Verlet skin and the rebuild test (half the skin) the same; velocity Verlet
  (``nve/sphere``) in both.

Two differences remain, and are why the physics is compared loosely rather than bit for bit:
grainlab clamps the total normal force at zero (LIGGGHTS lets the dashpot pull at the end of a
contact, ``limitForce off``), and grainlab caps the tangential force at mu times the elastic
normal force where LIGGGHTS uses the total normal force. The runs are also chaotic: the
trajectories of two engines with different round-off part within a few thousand steps, so the
comparison is statistical: the translational kinetic energy and the number of sphere-sphere
contacts (LIGGGHTS' ``contact/atom`` counts no wall contacts) at ten points of the run.
"""
from __future__ import annotations

import math
import os
import re
import shutil
import subprocess
import time

import numpy as np

from dem_core.ledger import E_KT

#: how to get the peer
INSTALL_HINT = ("LIGGGHTS is not on PATH: on Debian or Ubuntu, `apt-get install liggghts openmpi-bin` "
                "(LIGGGHTS-PUBLIC 3.8), then rerun `grainlab bench --peer liggghts`")
#: agreement of the physics between the engines over the run (see the module docstring): at each
#: thermo point the translational kinetic energy within KINETIC_TOLERANCE (relative), and the
#: number of contacts N within CONTACT_TOLERANCE * N plus two standard deviations of counting
#: noise, 2 sqrt(N) (two chaotic trajectories open and close different contacts)
CONTACT_TOLERANCE = 0.05
KINETIC_TOLERANCE = 0.05


def liggghts_binary() -> str | None:
    return shutil.which("liggghts") or shutil.which("lmp_liggghts")


def mpirun_binary() -> str | None:
    return shutil.which("mpirun") or shutil.which("mpiexec")


def liggghts_restitution(damping_factor: float) -> float:
    """The LIGGGHTS coefficientRestitution whose dashpot equals grainlab's Cn for ``Dn``."""
    if damping_factor <= 0:
        return 1.0
    b = damping_factor * math.sqrt(0.9)           # |beta| = Dn / sqrt(10/9)
    if b >= 1.0:
        raise ValueError(f"normal damping factor {damping_factor} has no LIGGGHTS restitution")
    return math.exp(-math.pi * b / math.sqrt(1.0 - b * b))


def write_deck(state: dict, folder: str, steps: int, thermo_every: int) -> str:
    """Write ``data.bench`` and ``in.bench`` for ``state`` into ``folder``; the input's path."""
    from lab import bench
    from dem_core.contact.damping import damping_from_restitution

    os.makedirs(folder, exist_ok=True)
    pos, rad = state["position"], state["radius"]
    vel, spin = state["velocity"], state["spin"]
    lx, ly, lz = state["box"]
    n = pos.shape[0]
    margin = 4.0 * float(rad.max())
    with open(os.path.join(folder, "data.bench"), "w") as fh:
        fh.write(f"LIGGGHTS data file written by grainlab from {state['name']} ({n} spheres)\n\n")
        fh.write(f"{n} atoms\n1 atom types\n\n")
        fh.write(f"{-margin:.10g} {lx + margin:.10g} xlo xhi\n{-margin:.10g} {ly + margin:.10g} ylo yhi\n"
                 f"{-margin:.10g} {lz + margin:.10g} zlo zhi\n\nAtoms\n\n")
        for i in range(n):
            fh.write(f"{i + 1} 1 {2.0 * rad[i]:.17g} {bench.DENSITY:.17g} "
                     f"{pos[i, 0]:.17g} {pos[i, 1]:.17g} {pos[i, 2]:.17g}\n")
        fh.write("\nVelocities\n\n")
        for i in range(n):
            fh.write(f"{i + 1} {vel[i, 0]:.17g} {vel[i, 1]:.17g} {vel[i, 2]:.17g} "
                     f"{spin[i, 0]:.17g} {spin[i, 1]:.17g} {spin[i, 2]:.17g}\n")
    young = 2.0 * bench.SHEAR_MODULUS * (1.0 + bench.POISSON)
    dn = damping_from_restitution(bench.RESTITUTION)
    e_l = liggghts_restitution(dn)
    skin = 0.2 * float(rad.min())                 # grainlab's default skin
    g = np.asarray(bench.GRAVITY, dtype=float)
    gmag = float(np.linalg.norm(g))
    gdir = g / gmag
    walls = [("xplane", 0.0), ("xplane", lx), ("yplane", 0.0), ("yplane", ly), ("zplane", 0.0), ("zplane", lz)]
    model = "model hertz tangential history"
    options = "tangential_damping off limitForce off"
    lines = [
        f"# grainlab benchmark state {state['name']}: {n} spheres, {steps} steps (written by grainlab bench --peer liggghts)",
        f"# E = 2 G (1 + nu) = {young:.6g} Pa; grainlab Dn = {dn:.10g} for e = {bench.RESTITUTION}: the LIGGGHTS",
        f"# restitution {e_l:.10g} gives the same dashpot (lab/peer_liggghts.py)",
        "atom_style granular", "atom_modify map array", "boundary f f f", "newton off",
        "communicate single vel yes", "units si", "hard_particles yes", "processors * * 1",
        "read_data data.bench",
        f"neighbor {skin:.10g} bin", "neigh_modify delay 0 every 1 check yes",
        f"fix m1 all property/global youngsModulus peratomtype {young:.10g}",
        f"fix m2 all property/global poissonsRatio peratomtype {bench.POISSON:.10g}",
        f"fix m3 all property/global coefficientRestitution peratomtypepair 1 {e_l:.12g}",
        f"fix m4 all property/global coefficientFriction peratomtypepair 1 {bench.FRICTION:.10g}",
        f"pair_style gran {model} {options}", "pair_coeff * *",
        f"timestep {bench.DT:.10g}",
        f"fix gravi all gravity {gmag:.10g} vector {gdir[0]:.10g} {gdir[1]:.10g} {gdir[2]:.10g}",
    ]
    for k, (kind, at) in enumerate(walls):
        lines.append(f"fix wall{k} all wall/gran {model} primitive type 1 {kind} {at:.17g} {options}")
    lines += ["fix integr all nve/sphere",
              "compute cn all contact/atom", "compute contacts all reduce sum c_cn",
              "thermo_style custom step atoms ke c_contacts", f"thermo {thermo_every}",
              "thermo_modify lost error norm no", f"run {steps}", ""]
    path = os.path.join(folder, "in.bench")
    with open(path, "w") as fh:
        fh.write("\n".join(lines))
    return path


_LOOP = re.compile(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms")


def parse_log(text: str) -> dict:
    """Loop time and thermo rows (step, atoms, ke [J], sum of contacts per atom) of a LIGGGHTS run."""
    m = _LOOP.search(text)
    if not m:
        raise RuntimeError("LIGGGHTS printed no 'Loop time' line")
    rows = []
    header = False
    for line in text.splitlines():
        words = line.split()
        if words[:2] == ["Step", "Atoms"] and len(words) == 4:
            header = True
            continue
        if header:
            try:
                rows.append([float(w) for w in words[:4]])
            except ValueError:
                header = False
    loop, procs, steps, atoms = float(m.group(1)), int(m.group(2)), int(m.group(3)), int(m.group(4))
    return {"loop_seconds": loop, "ranks": procs, "steps": steps, "atoms": atoms,
            "mps": atoms * steps / loop,
            "thermo": [{"step": int(r[0]), E_KT: r[2], "contacts": r[3] / 2.0}
                       for r in rows if len(r) == 4]}


def run_liggghts(folder: str, ranks: int, timeout: float = 1800.0) -> dict:
    exe = liggghts_binary()
    cmd = [exe, "-in", "in.bench", "-log", "none", "-echo", "none", "-nocite"]
    env = dict(os.environ)
    if ranks > 1:
        mpirun = mpirun_binary()
        if mpirun is None:
            raise RuntimeError("mpirun is not on PATH (Debian: apt-get install openmpi-bin)")
        cmd = [mpirun, "-np", str(ranks), "--bind-to", "none"] + cmd
        env.update(OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
                   OMPI_MCA_btl_vader_single_copy_mechanism="none")
    res = subprocess.run(cmd, cwd=folder, capture_output=True, text=True, errors="replace",
                         timeout=timeout, env=env)
    if res.returncode != 0:
        tail = (res.stdout + res.stderr).strip().splitlines()[-3:]
        raise RuntimeError(f"LIGGGHTS on {ranks} rank(s) failed (exit {res.returncode}): " + " | ".join(tail))
    return parse_log(res.stdout)


def _grainlab_kinetic(sim) -> float:
    v = sim.P.velocity
    return float(0.5 * np.sum(sim.P.mass * np.einsum("ij,ij->i", v, v)))


def run_grainlab(state: dict, threads: int, ledger: str, steps: int, thermo_every: int) -> dict:
    """One grainlab run of ``steps`` steps from ``state``: loop time and the same thermo rows."""
    import numba

    from lab import bench

    sim = bench.build_simulation(state, threads=threads, ledger=ledger)
    numba.set_num_threads(sim.threads)
    thermo = [{"step": 0, E_KT: _grainlab_kinetic(sim),
               "contacts": float(bench._contact_counts(sim)["contacts"])}]
    loop = 0.0
    done = 0
    while done < steps:
        k = min(thermo_every, steps - done)
        t0 = time.perf_counter()
        sim.advance(k)
        loop += time.perf_counter() - t0
        done += k
        c = bench._contact_counts(sim)
        thermo.append({"step": done, E_KT: _grainlab_kinetic(sim),
                       "contacts": float(c["contacts"])})
    n = sim.P.position.shape[0]
    return {"threads": sim.threads, "ledger": ledger, "loop_seconds": loop, "steps": steps, "atoms": n,
            "mps": n * steps / loop, "thermo": thermo, "compile_seconds": sim.compile_seconds,
            "threading_layer": sim.threading_layer}


def compare_physics(peer: dict, ours: dict) -> dict:
    """Relative differences of the thermo rows both engines printed at the same steps."""
    theirs = {r["step"]: r for r in peer["thermo"]}
    rows = []
    for r in ours["thermo"]:
        t = theirs.get(r["step"])
        if t is None or r["step"] == 0:
            continue
        ke = (r[E_KT] - t[E_KT]) / max(t[E_KT], 1e-300)
        cc = (r["contacts"] - t["contacts"]) / max(t["contacts"], 1.0)
        allowed = CONTACT_TOLERANCE * t["contacts"] + 2.0 * math.sqrt(t["contacts"])
        rows.append({"step": r["step"], "kinetic_grainlab": r[E_KT],
                     "kinetic_liggghts": t[E_KT], "kinetic_rel": ke,
                     "contacts_grainlab": r["contacts"], "contacts_liggghts": t["contacts"],
                     "contacts_rel": cc, "contacts_ok": abs(r["contacts"] - t["contacts"]) <= allowed})
    worst_ke = max((abs(r["kinetic_rel"]) for r in rows), default=math.nan)
    worst_cc = max((abs(r["contacts_rel"]) for r in rows), default=math.nan)
    return {"rows": rows, "worst_kinetic_rel": worst_ke, "worst_contacts_rel": worst_cc,
            "agree": bool(rows) and worst_ke <= KINETIC_TOLERANCE and all(r["contacts_ok"] for r in rows)}


def run_peer(state: dict, folder: str, steps: int = 20000, rounds: int = 2, threads=(1, 2),
             ledger=("on", "off"), thermo_every: int | None = None, log=print) -> dict:
    """Both engines alternately, ``rounds`` times; speeds, ratios and the physics check."""
    from lab.bench import git_state, machine_info

    thermo_every = thermo_every or max(1, steps // 10)
    exe = liggghts_binary()
    out = {"kind": "grainlab against LIGGGHTS", "state": state["name"], "source": state.get("source"),
           "n": int(state["position"].shape[0]), "steps": steps, "rounds": rounds,
           "thermo_every": thermo_every, "machine": machine_info(), "git": git_state(),
           "threads": list(threads), "ledger": list(ledger), "runs": [], "liggghts": None,
           "tolerances": {E_KT: KINETIC_TOLERANCE, "contacts": CONTACT_TOLERANCE}}
    if exe is None:
        log("grainlab bench --peer liggghts: " + INSTALL_HINT + "; timing grainlab alone")
        out["liggghts"] = {"found": False, "hint": INSTALL_HINT}
    else:
        write_deck(state, folder, steps, thermo_every)
        ver = subprocess.run([exe, "-log", "none", "-h"], capture_output=True, text=True, errors="replace",
                             cwd=folder).stdout
        first = next((ln.strip() for ln in ver.splitlines() if ln.strip().startswith("LIGGGHTS")), "LIGGGHTS")
        mpirun = mpirun_binary()
        out["liggghts"] = {"found": True, "binary": os.path.basename(exe), "version": first,
                           "mpirun": os.path.basename(mpirun) if mpirun else None}
        log(f"LIGGGHTS deck for {state['name']} written to {folder}")
    for r in range(rounds):
        for t in threads:
            if exe is not None and (t == 1 or mpirun_binary()):
                log(f"round {r + 1}/{rounds}: LIGGGHTS on {t} rank(s), {steps} steps ...")
                res = run_liggghts(folder, t)
                res.update(engine="liggghts", round=r, threads=t, ledger="none")
                out["runs"].append(res)
                log(f"  {res['mps'] / 1e6:.2f} M particle-steps/s")
            for mode in ledger:
                log(f"round {r + 1}/{rounds}: grainlab on {t} thread(s), ledger {mode}, {steps} steps ...")
                res = run_grainlab(state, t, mode, steps, thermo_every)
                res.update(engine="grainlab", round=r)
                out["runs"].append(res)
                log(f"  {res['mps'] / 1e6:.2f} M particle-steps/s")
    summarize_peer(out)
    return out


def summarize_peer(out: dict) -> None:
    """Medians per configuration, ratios against LIGGGHTS on as many ranks, physics agreement."""
    groups = {}
    for run in out["runs"]:
        key = (run["engine"], run["threads"], run["ledger"])
        groups.setdefault(key, []).append(run["mps"])
    table = []
    for (engine, t, mode), vals in sorted(groups.items(), key=lambda kv: (kv[0][1], kv[0][0] != "liggghts", kv[0][2])):
        med = float(np.median(vals))
        peer = groups.get(("liggghts", t, "none"))
        table.append({"engine": engine, "threads": t, "ledger": mode, "median_mps": med,
                      "values": [float(v) for v in vals],
                      "ratio_to_liggghts": (med / float(np.median(peer))) if peer and engine == "grainlab" else None})
    out["table"] = table
    reference = next((r for r in out["runs"] if r["engine"] == "liggghts" and r["threads"] == 1), None)
    checks = []
    if reference is not None:
        for run in out["runs"]:
            if run is reference:
                continue
            if run["engine"] == "liggghts" and run["threads"] == 1:
                continue                   # the same serial run again: identical by construction
            c = compare_physics(reference, run)
            checks.append({"engine": run["engine"], "threads": run["threads"], "ledger": run["ledger"],
                           "round": run["round"], **{k: c[k] for k in ("worst_kinetic_rel", "worst_contacts_rel", "agree")},
                           "rows": c["rows"]})
    out["physics"] = checks
    out["agree"] = all(c["agree"] for c in checks) if checks else None


def render_markdown(out: dict, command: str) -> str:
    m = out["machine"]
    lines = ["# grainlab against LIGGGHTS, alternately in one run", "",
             f"`{command}`: {out['n']} spheres ({out['state']}), {out['steps']} steps per run, "
             f"{out['rounds']} rounds; {m.get('cpu_model', '?')}, {m.get('usable_cpus', '?')} usable cores; "
             f"grainlab git {out['git'].get('revision', '?')}.", ""]
    lig = out["liggghts"] or {}
    if not lig.get("found"):
        lines += [f"**LIGGGHTS was not run**: {lig.get('hint', INSTALL_HINT)}.", ""]
    else:
        lines += [f"Peer: {lig['version']} (`{lig['binary']}`), the deck in `lab/peer_liggghts.py`'s "
                  "terms: the same spheres, walls, Hertz-Mindlin law, dashpot, friction, dt and skin.", ""]
    lines += ["Per round the order is: LIGGGHTS serial, grainlab 1 thread (ledger on, off), LIGGGHTS 2 MPI "
              "ranks, grainlab 2 threads (ledger on, off). Speed: million particle-steps per second of the "
              "stepping loop, median over rounds (every round's value in brackets).", "",
              "| engine | threads / ranks | energy ledger | speed [M/s] | grainlab / LIGGGHTS |",
              "|---|---|---|---|---|"]
    for row in out["table"]:
        vals = ", ".join(f"{v / 1e6:.2f}" for v in row["values"])
        ratio = f"{row['ratio_to_liggghts']:.2f}" if row["ratio_to_liggghts"] else ""
        lines.append(f"| {row['engine']} | {row['threads']} | {row['ledger']} | "
                     f"{row['median_mps'] / 1e6:.2f} ({vals}) | {ratio} |")
    if out.get("physics"):
        tol = out["tolerances"]
        lines += ["", "## Do the engines agree on the physics?", "",
                  f"Against LIGGGHTS serial of round 1, at every {out['thermo_every']} steps: the largest relative "
                  f"difference of the translational kinetic energy (tolerance {tol[E_KT]:.0%}) "
                  f"and of the number of sphere-sphere contacts N (tolerance {tol['contacts']:.0%} of N plus 2 sqrt(N), "
                  "the counting noise of two chaotic trajectories).", "",
                  "| run | round | kinetic energy | contacts | agree |", "|---|---|---|---|---|"]
        for c in out["physics"]:
            name = (f"grainlab {c['threads']} thread(s), ledger {c['ledger']}" if c["engine"] == "grainlab"
                    else f"LIGGGHTS {c['threads']} MPI rank(s)")
            lines.append(f"| {name} | {c['round'] + 1} | {c['worst_kinetic_rel']:.2e} | {c['worst_contacts_rel']:.2e} | "
                         f"{'yes' if c['agree'] else 'NO'} |")
        first = out["physics"][0]["rows"]
        if first:
            ref_run = next(c for c in out["physics"] if c["engine"] == "grainlab")
            lines += ["", "grainlab 1 thread (first run) and LIGGGHTS serial along the run:", "",
                      "| step | kinetic energy, grainlab [J] | LIGGGHTS [J] | contacts, grainlab | LIGGGHTS |",
                      "|---|---|---|---|---|"]
            for r in ref_run["rows"]:
                lines.append(f"| {r['step']} | {r['kinetic_grainlab']:.6e} | {r['kinetic_liggghts']:.6e} | "
                             f"{r['contacts_grainlab']:.0f} | {r['contacts_liggghts']:.0f} |")
    speed = {(r["engine"], r["threads"], r["ledger"]): r for r in out["table"]}
    notes = []
    for t in out["threads"]:
        on = speed.get(("grainlab", t, "on"))
        if on and on["ratio_to_liggghts"]:
            notes.append(f"{t} thread(s), ledger on: {on['ratio_to_liggghts']:.2f}x LIGGGHTS")
    if notes:
        lines += ["", "Target of issue 13 (ledger on, >= 1.5x LIGGGHTS on as many cores): " + "; ".join(notes) + "."]
    lines.append("")
    return "\n".join(lines)
