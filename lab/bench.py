"""Throughput benchmark of the step loop (``grainlab bench``): measurement only.

What is measured, on the paper's chrome-steel spheres (R = 0.992 mm, rho = 7800 kg/m^3,
G = 79 GPa, nu = 0.28) in a closed steel box, mu = 0.096 on spheres and walls, e = 0.9,
Mindlin tangential law, gravity 9.81 m/s^2 down, fixed dt = 1e-7 s:

* throughput: particle-steps/s and contact-steps/s of ``Simulation.advance`` (median of
  ``repeats`` runs of ``steps`` steps after ``warmup`` steps), for every configuration
  (threads x ledger on/off) of a state;
* the time split of one step, the step loop's compiled passes timed one by one on the live
  state (``_time_passes``: snapshot, repeated calls with the loop's own arguments, restore):
  contact detection (``Simulation._rebuild``, per call and amortised over the observed rebuild
  interval), forces (the contact pass with the ledger off), ledger (contact pass ledger on minus
  ledger off, same state, same threads), integration (``opening_kick_drift`` +
  ``closing_kick``), chunk reduction (``reduce_chunks``, more than one thread), other (the rest
  of the step measured by ``advance`` in the same block: wall loads, servo, Verlet test,
  watchdog), output (``RunWriter.sample`` / ``frame`` to a temporary file, per call and at a
  stated cadence);
* compile time: ``Simulation.compile_seconds`` of every configuration, and the time to the
  first step of a fresh process with an empty Numba cache (``NUMBA_CACHE_DIR`` set to a new
  directory) and with that cache warm;
* the per-particle cost at ~3,000 / 11,700 / 100,000 (and optionally 1,000,000) particles,
  and the same for copies of the reference packings that first ran ``SETTLE_STEPS`` steps of
  the benchmark's law (nearly equal contact density; ``settle_state``), 1 thread.

Fair ratios on a noisy, shared machine: the ledger modes of one thread count live in one worker
process (``python -m lab.bench worker ...``) and are advanced in lockstep (the same number
of steps, in a rotating order), so that ledger on/off ratios compare the same physical state
measured in the same epoch of machine load; rounds during which other processes kept the CPUs
busy are discarded and rerun after waiting for a quiet machine (``Protocol.max_other_load``).
Each thread count has its own fresh worker (``NUMBA_NUM_THREADS`` = its thread count), so a
1-thread run never shares its process with an idle thread pool; every worker runs the same
protocol from the same file, so all configurations of a state are timed at the same simulated
times. Fresh workers also bound the memory of the large states.

Large states are made by tiling the 11,700-particle packing in x and y: copy k (kx, ky) is the
packing shifted by (kx Lx, ky Ly, 0), velocities and spins copied, and the box is enlarged to
(nx Lx, ny Ly, H) with its six walls. The local structure (contacts per particle, Verlet pairs
per particle) is that of the reference packing, which a per-particle cost comparison needs; the
interior seams replace the former side walls by free faces (no image overlaps another: the
seam check in the report counts image pairs closer than 2R).

Nothing here changes the solver; the split calls the solver's own compiled passes with the
arguments ``solver.build_stepper`` passes them (``_pass_args``, the one place to keep in step
with the loop).
"""
from __future__ import annotations

import datetime as _dt
import json
import math
import os
import platform
import re
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field

import numpy as np

# ---------------------------------------------------------------------------- the reference scene
RADIUS = 0.992e-3          # [m]
DENSITY = 7800.0           # [kg/m^3]
SHEAR_MODULUS = 79.0e9     # [Pa]
POISSON = 0.28             # [1]
FRICTION = 0.096           # [1] spheres and walls
RESTITUTION = 0.9          # [1]
DT = 1.0e-7                # [s]
GRAVITY = (0.0, 0.0, -9.81)
REFERENCE_FILES = ("dense_3000.csv", "dense_11700.csv")
ACCEPTANCE_STATE = "dense_11700"
TILE_SOURCE = "dense_11700.csv"
SETTLE_STEPS = 20000       # steps the settled copies of the reference packings run first
ACCEPTANCE = {"one_thread_mps": 6.0, "two_thread_mps": 10.0, "ledger_overhead": 0.25,
              "scaling_ratio": 1.5}
LIGGGHTS = {"one_thread_mps": (5.1, 5.9), "two_thread_mps": (8.7, 9.9)}
# output cadence used for the "output" share: `grainlab run` writes 500 samples and 10 frames
# per run; for a run of 1e6 steps (0.1 s at dt = 1e-7 s) that is a sample every 2,000 steps
# and a frame every 100,000 steps
OUTPUT_CADENCE = {"sample_every": 2000, "frame_every": 100000}
LEDGER_MODES = {"on": (True, True), "off": (False, False), "on-nopp": (True, False)}


@dataclass
class Protocol:
    """How long each configuration runs (all in steps)."""

    warmup: int = 200          # steps before timing (after the construction's compile)
    repeats: int = 7           # timed advance() calls; the median is reported
    steps: int = 500           # steps per timed call
    split_blocks: int = 4      # blocks of (advance(split_steps) timed, split_steps pass calls)
    split_steps: int = 50
    rebuild_repeats: int = 5   # timed Simulation._rebuild() calls
    output: bool = True        # time RunWriter.sample / frame (1-thread, ledger-on simulation)
    sample_repeats: int = 64
    # quiet windows: a round (every configuration once) during which other processes kept more
    # CPUs busy than the machine can spare beside this worker's threads (at least
    # ``max_other_load``) is discarded and run again after waiting for the CPUs to clear, up to
    # ``max_retries`` times per round and ``max_wait_total`` s of waiting per worker
    max_other_load: float = 0.3
    max_retries: int = 4
    max_wait_total: float = 0.0
    abort_when_busy: bool = False   # give up a worker whose round stays disturbed (MachineBusy)


@dataclass
class Config:
    threads: int
    ledger: str = "on"         # "on" | "off" | "on-nopp" (ledger on, per-particle shares off)

    @property
    def key(self) -> str:
        return f"t{self.threads}-{self.ledger}"


# ---------------------------------------------------------------------------- states
def repo_root() -> str:
    return os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def reference_dir() -> str | None:
    """Where the reference packings live: $GRAINLAB_BENCH_DATA, <repo>/shared/bench or ../shared/bench."""
    cands = [os.environ.get("GRAINLAB_BENCH_DATA", ""), os.path.join(repo_root(), "shared", "bench"),
             os.path.join(os.path.dirname(repo_root()), "shared", "bench")]
    for d in cands:
        if d and all(os.path.exists(os.path.join(d, f)) for f in REFERENCE_FILES):
            return d
    return None


def load_state(path: str) -> dict:
    """A state file (see ``scene.read_state_csv``) with its box ``0<x,y<L`` and lid ``0<z<H``."""
    from dem_core.errors import SceneError
    from dem_core.scene import header_value, read_state_csv

    pos, rad, vel, spin = read_state_csv(path)
    lid = header_value(path, r"0<z<([0-9.eE+-]+)")
    side = header_value(path, r"0<x,y<([0-9.eE+-]+)")
    if lid is None:
        raise SceneError(f"{path}: no lid height '0<z<H' in the header")
    if side is None:
        side = 0.060
    n = pos.shape[0]
    from dem_core.output import portable_path

    source = portable_path(path)
    ref = reference_dir()
    if ref is not None and os.path.dirname(os.path.abspath(path)) == os.path.abspath(ref):
        source = os.path.join("<reference packings>", os.path.basename(path))
    return {"name": os.path.splitext(os.path.basename(path))[0], "source": source,
            "position": pos, "radius": rad,
            "velocity": np.zeros((n, 3)) if vel is None else vel,
            "spin": np.zeros((n, 3)) if spin is None else spin,
            "box": (float(side), float(side), float(lid)), "tiles": (1, 1)}


TILINGS = ("mirror", "shift")


def tile_state(state: dict, nx: int, ny: int, method: str = "mirror") -> dict:
    """The packing repeated nx x ny times in x and y, the box enlarged to (nx Lx, ny Ly, H).

    ``method="shift"``: tile (kx, ky) is the packing shifted by (kx Lx, ky Ly, 0) (periodic
    images). The interior seams become free faces: the side-wall contacts vanish and, since the
    settled packing leans on its side walls, each tile relaxes laterally during the run.
    ``method="mirror"``: tile (kx, ky) is also shifted by (kx Lx, ky Ly, 0), but reflected in x
    when kx is odd and in y when ky is odd (positions, velocities, and spins as axial vectors),
    so each seam is a mirror plane: a sphere that touched a side wall now touches its own image,
    and the lateral confinement of the packing is kept. Velocities and spins are copied.

    The result carries ``seam_contacts``: image pairs closer than R_i + R_j across an interior
    seam (none for "shift"; for "mirror", the mirrored side-wall contacts).
    """
    if method not in TILINGS:
        raise ValueError(f"tiling {method!r}: expected one of {TILINGS}")
    lx, ly, lz = state["box"]
    pos, vel, spin = [], [], []
    for kx in range(nx):
        for ky in range(ny):
            p = state["position"].copy()
            v = state["velocity"].copy()
            w = state["spin"].copy()
            if method == "mirror" and kx % 2:          # reflect x: polar -x, axial (x, -y, -z)
                p[:, 0] = lx - p[:, 0]
                v[:, 0] *= -1.0
                w[:, 1] *= -1.0
                w[:, 2] *= -1.0
            if method == "mirror" and ky % 2:          # reflect y: polar -y, axial (-x, y, -z)
                p[:, 1] = ly - p[:, 1]
                v[:, 1] *= -1.0
                w[:, 0] *= -1.0
                w[:, 2] *= -1.0
            p[:, 0] += kx * lx
            p[:, 1] += ky * ly
            pos.append(p)
            vel.append(v)
            spin.append(w)
    reps = nx * ny
    out = {"name": f"{state['name']}_{method}{nx}x{ny}", "source": state["source"],
           "position": np.ascontiguousarray(np.concatenate(pos)),
           "radius": np.tile(state["radius"], reps),
           "velocity": np.ascontiguousarray(np.concatenate(vel)),
           "spin": np.ascontiguousarray(np.concatenate(spin)),
           "box": (nx * lx, ny * ly, lz), "tiles": (nx, ny), "tiling": method,
           "settled": state.get("settled")}
    out["seam_contacts"] = seam_overlaps(out, lx, ly)
    return out


def seam_overlaps(state: dict, lx: float, ly: float) -> int:
    """Pairs of spheres closer than R_i + R_j across an interior seam x = k lx or y = k ly."""
    from scipy.spatial import cKDTree

    pos, rad = state["position"], state["radius"]
    nx, ny = state["tiles"]
    reach = 2.0 * float(rad.max())
    fx = np.mod(pos[:, 0], lx)
    fy = np.mod(pos[:, 1], ly)
    near = np.minimum(fx, lx - fx) < reach
    near |= np.minimum(fy, ly - fy) < reach
    sel = np.flatnonzero(near)
    if sel.size < 2 or nx * ny == 1:
        return 0
    tree = cKDTree(pos[sel])
    pairs = tree.query_pairs(reach, output_type="ndarray")
    if pairs.size == 0:
        return 0
    a, b = sel[pairs[:, 0]], sel[pairs[:, 1]]
    d = np.linalg.norm(pos[a] - pos[b], axis=1)
    touching = d < rad[a] + rad[b]
    # across a seam: the two lie in different tiles
    ta = np.floor(pos[a, 0] / lx) * ny + np.floor(pos[a, 1] / ly)
    tb = np.floor(pos[b, 0] / lx) * ny + np.floor(pos[b, 1] / ly)
    return int(np.count_nonzero(touching & (ta != tb)))


def tiles_for(target: int, n_source: int) -> tuple:
    """The square tiling (k, k) whose particle count is closest to ``target``."""
    k = max(1, int(round(math.sqrt(target / n_source))))
    return k, k


def settle_state(state: dict, steps: int) -> dict:
    """The state after ``steps`` steps of the benchmark's own law (1 thread, ledger off).

    The reference packings are not at rest under this law: in the first few thousand steps
    dense_3000 loses half its contacts and dense_11700 gains a fifth, and both then climb
    towards about two contacts per particle. A per-particle cost compared across the raw files
    therefore mixes the size with the contact density; after ``SETTLE_STEPS`` steps both
    reference packings hold about 1.9-2.1 contacts per particle, so their costs (and that of the
    settled 11,700 packing tiled) compare the size alone. Positions, velocities and spins are
    carried over; tangential spring history is not (it is rebuilt within a few steps).
    """
    sim = build_simulation(state, threads=1, ledger="off")
    sim.advance(int(steps))
    d = sim.state_by_id()
    return dict(state, name=f"{state['name']}_settled{int(steps)}",
                position=np.ascontiguousarray(d["position"]),
                velocity=np.ascontiguousarray(d["velocity"]),
                spin=np.ascontiguousarray(d["spin"]), settled=int(steps))


def build_simulation(state: dict, threads: int = 1, ledger: str = "on"):
    """The benchmark's ``Simulation`` of a state (see the module docstring for the parameters)."""
    from dem_core import Interaction, Material, Simulation, box_walls

    led, per_particle = LEDGER_MODES[ledger]
    sphere = Material.from_shear_modulus("chrome_steel", DENSITY, SHEAR_MODULUS, POISSON)
    wall = Material.from_shear_modulus("steel_wall", DENSITY, SHEAR_MODULUS, POISSON)
    return Simulation(position=state["position"], radius=state["radius"],
                      velocity=state["velocity"], spin=state["spin"],
                      particle_material="chrome_steel", materials=[sphere, wall],
                      walls=box_walls([0.0, 0.0, 0.0], state["box"], "steel_wall"),
                      interactions=[Interaction(friction=FRICTION, restitution=RESTITUTION)],
                      tangential="mindlin", dt=DT, gravity=GRAVITY, threads=threads,
                      ledger=led, particle_energy=per_particle)


# ---------------------------------------------------------------------------- pass timing
def _pass_args(sim):
    """Arguments of the compiled passes exactly as ``solver.build_stepper``'s loop passes them
    on a non-sample, non-record step: (contact pass, opening kick-drift, closing kick)."""
    P, C, WP, W, K = sim.P, sim.C, sim.WP, sim.W, sim.K
    contact = (P, C, WP, W, K, sim.table, sim.dt, False, False)
    opening = (P.position, P.velocity, P.velocity_pred, P.spin, P.spin_pred, P.force, P.torque,
               P.roll_torque, P.inv_mass, P.inv_inertia, sim.gravity, sim.dt, P.ref_position,
               K.chunk_lo, K.chunk_hi, K.disp)
    closing = (P.position, P.velocity, P.spin, P.force, P.torque, P.roll_torque,
               P.roll_strength, P.mass, P.inv_mass, P.inertia, P.inv_inertia, sim.gravity,
               sim.dt, sim.spec.rolling, False, False, K.chunk_lo, K.chunk_hi, K.kin,
               K.dissipation)
    return contact, opening, closing


PASSES = ("opening_kick_drift", "contact_pass", "reduce_chunks", "closing_kick")


def _snapshot(sim) -> list:
    """Copies of every array of the simulation's state (restored in place by ``_restore``)."""
    return [(a, a.copy()) for tup in (sim.P, sim.C, sim.WP, sim.W, sim.K) for a in tup
            if isinstance(a, np.ndarray)]


def _restore(snap) -> None:
    for a, saved in snap:
        a[...] = saved


def _time_passes(sim, n_reps: int) -> dict:
    """Time the step loop's compiled passes one by one on the live state [s per call].

    ``n_reps`` times: opening kick-drift, contact pass, chunk reduction (more than one chunk),
    closing kick, each called with the step loop's own arguments and timed alone. The state
    is snapshotted first and restored afterwards, so the simulation continues exactly where it
    was (the repetitions are not physical steps: no Verlet test, no wall loads).
    """
    from dem_core.integrate import integrators, reduce_chunks

    opening_kick_drift, closing_kick = integrators(sim.spec.parallel)

    K = sim.K
    clock = time.perf_counter
    times = {p: [] for p in PASSES}
    contact, opening, closing = _pass_args(sim)
    multi = K.chunk_lo.shape[0] > 1
    rolling = sim.spec.rolling
    snap = _snapshot(sim)
    try:
        for _ in range(n_reps):
            t0 = clock()
            opening_kick_drift(*opening)
            t1 = clock()
            sim._contact_pass(*contact)
            t2 = clock()
            if multi:
                reduce_chunks(K.acc_force, K.acc_torque, K.acc_roll, rolling, K.chunk_lo,
                              K.span_hi)
            t3 = clock()
            closing_kick(*closing)
            t4 = clock()
            times["opening_kick_drift"].append(t1 - t0)
            times["contact_pass"].append(t2 - t1)
            times["reduce_chunks"].append(t3 - t2 if multi else 0.0)
            times["closing_kick"].append(t4 - t3)
    finally:
        _restore(snap)
    sim._record_valid = False
    return times


def _dispatch_overhead(reps: int = 2000) -> float:
    """Python-to-Numba call cost of a pass with no work (an empty chunk list) [s]."""
    from dem_core.integrate import opening_kick_drift

    z3 = np.zeros((1, 3))
    z1 = np.zeros(1)
    e = np.zeros(0, np.int64)
    args = (z3, z3, z3, z3, z3, z3, z3, z3, z1, z1, np.zeros(3), 1e-7, z3, e, e, np.zeros(0))
    opening_kick_drift(*args)
    ts = []
    for _ in range(reps):
        t = time.perf_counter()
        opening_kick_drift(*args)
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


# ---------------------------------------------------------------------------- one state, all configs
def _usage() -> tuple:
    """(CPU seconds of all threads of this process, involuntary context switches so far)."""
    try:
        import resource

        ru = resource.getrusage(resource.RUSAGE_SELF)
        return ru.ru_utime + ru.ru_stime, ru.ru_nivcsw
    except ImportError:
        return time.process_time(), 0


def _machine_busy():
    """(busy CPU seconds of the whole machine so far, wall clock) from /proc/stat, or None."""
    try:
        with open("/proc/stat") as fh:
            f = [int(x) for x in fh.readline().split()[1:]]
    except (OSError, ValueError):
        return None
    idle = f[3] + (f[4] if len(f) > 4 else 0)
    return (sum(f[:8]) - idle) / os.sysconf("SC_CLK_TCK"), time.perf_counter()


def other_load(start, ours_start) -> float | None:
    """CPUs kept busy by other processes since ``start`` (machine busy minus this process)."""
    end = _machine_busy()
    if start is None or end is None:
        return None
    ours = _usage()[0] - ours_start
    return max(0.0, (end[0] - start[0] - ours) / (end[1] - start[1]))


def wait_quiet(max_wait: float, log, threshold: float = 0.15) -> dict:
    """Wait up to ``max_wait`` s until other processes use less than ``threshold`` CPUs."""
    t0 = time.perf_counter()
    busy = None
    while True:
        a, u = _machine_busy(), _usage()[0]
        time.sleep(2.0)
        busy = other_load(a, u)
        waited = time.perf_counter() - t0
        if busy is None or busy < threshold or waited >= max_wait:
            break
        log(f"  waiting for a quiet machine: other processes use {busy:.2f} CPUs ({waited:.0f} s)")
    return {"waited_seconds": time.perf_counter() - t0, "other_load_cpus": busy}


class MachineBusy(RuntimeError):
    """Other processes kept the CPUs this measurement needs, and the patience is spent."""


class _QuietGate:
    """Decides whether a measured round was disturbed by other processes and must be redone."""

    def __init__(self, protocol: Protocol, log, threads: int = 1):
        self.p = protocol
        self.log = log
        # others may use the CPUs this worker's threads leave free
        self.allowed = max(protocol.max_other_load, _cpus() - threads + 0.1)
        self.tries = 0
        self.discarded = 0
        self.kept_disturbed = 0
        self.waited = 0.0

    def retry(self, busy, what: str, detail: str = "") -> bool:
        if busy is None or busy <= self.allowed:
            self.tries = 0
            return False
        if self.tries >= self.p.max_retries or self.waited >= self.p.max_wait_total:
            if self.p.abort_when_busy:
                raise MachineBusy(f"{what}: other processes used {busy:.2f} CPUs (more than the "
                                  f"{self.allowed:.2f} this worker leaves free) and the patience is spent")
            self.log(f"  {what}: other processes used {busy:.2f} CPUs; kept (retries exhausted)")
            self.kept_disturbed += 1
            self.tries = 0
            return False
        self.tries += 1
        self.discarded += 1
        self.log(f"  {what}: discarded ({detail}; other processes used {busy:.2f} CPUs), "
                 "waiting for a quiet machine")
        left = max(0.0, self.p.max_wait_total - self.waited)
        self.waited += wait_quiet(min(60.0, left), self.log, self.allowed)["waited_seconds"]
        return True


def _cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def _loadavg():
    return list(os.getloadavg()) if hasattr(os, "getloadavg") else None


def _set_threads(sim):
    import numba

    numba.set_num_threads(sim.threads)


def _contact_counts(sim) -> dict:
    e = sim.energies()
    n = sim.P.position.shape[0]
    pp, pw = int(e["contacts"]), int(e["wall_contacts"])
    return {"contacts": pp, "wall_contacts": pw, "sliding": int(e["sliding_contacts"]),
            "contacts_per_particle": (pp + pw) / n, "coordination": (2 * pp + pw) / n,
            "verlet_pairs_per_particle": int(sim.C.row_start[-1]) / n,
            "wall_pairs_per_particle": int(sim.WP.count[0]) / n}


def _stats(values) -> dict:
    a = np.asarray(values, dtype=np.float64)
    return {"median": float(np.median(a)), "min": float(a.min()), "max": float(a.max()),
            "values": [float(v) for v in a]}


def _throughput(sims, keys, rotated, runs, protocol, gate, name, n, log):
    """The timed advance() rounds (every configuration once per round, rotating order)."""
    r = 0
    while r < protocol.repeats:
        one = {}
        b0, o0 = _machine_busy(), _usage()[0]
        for k in rotated(r):
            sim = sims[k]
            _set_threads(sim)
            rb = sim.rebuilds
            u0 = _usage()
            c0 = time.thread_time()
            t0 = time.perf_counter()
            sim.advance(protocol.steps)
            dt = time.perf_counter() - t0
            cpu_main = time.thread_time() - c0
            u1 = _usage()
            e = sim.energies()
            one[k] = (dt, cpu_main, (u1[0] - u0[0]) / dt, (u1[1] - u0[1]) / dt,
                      (e["contacts"] + e["wall_contacts"]) * protocol.steps / dt, sim.rebuilds - rb)
        rates = ", ".join(f"{k} {n * protocol.steps / one[k][0] / 1e6:.2f} M" for k in keys)
        if gate.retry(other_load(b0, o0), f"{name} repeat {r + 1}", rates):
            continue
        for k in keys:
            dt, cpu_main, cw, pre, cs, nrb = one[k]
            runs[k]["seconds"].append(dt)
            runs[k]["main_thread_cpu_seconds"].append(cpu_main)
            runs[k]["cpu_over_wall"].append(cw)
            runs[k]["preemptions_per_second"].append(pre)
            runs[k]["contact_steps"].append(cs)
            runs[k]["rebuilds"] += nrb
        log(f"  {name} repeat {r + 1}/{protocol.repeats}: {rates}")
        r += 1


def _not_measured(state, n, keys, reason, log, gate, others=None) -> dict:
    log(f"  {state['name']}: not measured: {reason}")
    return {"name": state["name"], "source": state["source"], "particles": n,
            "box": list(state["box"]), "tiles": list(state["tiles"]),
            "seam_contacts": state.get("seam_contacts", 0), "tiling": state.get("tiling"),
            "settled": state.get("settled"), "split_error": None, "output": None, "configs": {},
            "not_measured": {"configs": keys, "reason": reason},
            "load_average_start": _loadavg(), "load_average_end": _loadavg(),
            "other_load_cpus": others, "discarded_rounds": gate.discarded,
            "quiet_wait_seconds": gate.waited, "kept_disturbed_rounds": gate.kept_disturbed,
            "allowed_other_load_cpus": gate.allowed}


def measure_state(state: dict, configs, protocol: Protocol, log=None) -> dict:
    """Build every configuration of one state and measure it (see the module docstring)."""
    import gc

    log = log or (lambda msg: print(msg, file=sys.stderr, flush=True))
    n = int(state["position"].shape[0])
    sims = {}
    build = {}
    for cfg in configs:
        t0 = time.perf_counter()
        sim = build_simulation(state, cfg.threads, cfg.ledger)
        build[cfg.key] = {"construct_seconds": time.perf_counter() - t0,
                          "compile_seconds": sim.compile_seconds, "threads": sim.threads,
                          "spec": sim.spec.canonical(), "requested_threads": cfg.threads}
        sims[cfg.key] = sim
        log(f"  {state['name']} {cfg.key}: built in {build[cfg.key]['construct_seconds']:.1f} s "
            f"(compile_seconds {sim.compile_seconds:.1f})")
    keys = list(sims)
    base_rebuilds = {k: sims[k].rebuilds for k in keys}

    def rotated(r):
        s = r % len(keys)
        return keys[s:] + keys[:s]

    gate = _QuietGate(protocol, log, max(c.threads for c in configs))
    b0, o0 = _machine_busy(), _usage()[0]
    for k in keys:
        _set_threads(sims[k])
        sims[k].advance(protocol.warmup)
    start_counts = {k: _contact_counts(sims[k]) for k in keys}
    try:   # a worker the machine cannot host is given up before its timed runs
        busy = other_load(b0, o0)
        if (protocol.abort_when_busy and busy is not None and busy > gate.allowed
                and protocol.max_wait_total <= 0):
            raise MachineBusy(f"warm-up: other processes used {busy:.2f} CPUs (more than the "
                              f"{gate.allowed:.2f} this worker leaves free) and the patience is spent")
    except MachineBusy as exc:
        return _not_measured(state, n, keys, str(exc), log, gate)
    # ---------------------------------------------------------------- throughput
    runs = {k: {"seconds": [], "contact_steps": [], "rebuilds": 0, "cpu_over_wall": [],
                "preemptions_per_second": [], "main_thread_cpu_seconds": []} for k in keys}
    load_start = _loadavg()
    busy0, ours0 = _machine_busy(), _usage()[0]
    try:
        _throughput(sims, keys, rotated, runs, protocol, gate, state["name"], n, log)
    except MachineBusy as exc:
        return _not_measured(state, n, keys, str(exc), log, gate, other_load(busy0, ours0))
    end_counts = {k: _contact_counts(sims[k]) for k in keys}
    others = other_load(busy0, ours0)

    end_counts = {k: _contact_counts(sims[k]) for k in keys}
    others = other_load(busy0, ours0)
    # ---------------------------------------------------------------- split
    split = {k: {"advance_step_seconds": [], "passes": {p: [] for p in PASSES}} for k in keys}
    split_error = None
    try:
        b = 0
        while b < protocol.split_blocks:
            one = {}
            b0, o0 = _machine_busy(), _usage()[0]
            for k in rotated(b):
                sim = sims[k]
                _set_threads(sim)
                t0 = time.perf_counter()
                sim.advance(protocol.split_steps)
                one[k] = ((time.perf_counter() - t0) / protocol.split_steps,
                          _time_passes(sim, protocol.split_steps))
            if gate.retry(other_load(b0, o0), f"{state['name']} split block {b + 1}"):
                continue
            for k in keys:
                split[k]["advance_step_seconds"].append(one[k][0])
                for p in PASSES:
                    split[k]["passes"][p] += one[k][1][p]
            b += 1
    except Exception as exc:  # noqa: BLE001 - the solver's internals changed: say so, keep the rest
        split_error = f"{type(exc).__name__}: {exc}"
        log(f"  split failed: {split_error}")
    # ---------------------------------------------------------------- rebuild
    steps_taken = {k: sims[k].step for k in keys}
    rebuilds_seen = {k: sims[k].rebuilds - base_rebuilds[k] for k in keys}
    rebuild = {}
    for k in keys:
        sim = sims[k]
        _set_threads(sim)
        ts = []
        for _ in range(protocol.rebuild_repeats):
            t0 = time.perf_counter()
            sim._rebuild()
            ts.append(time.perf_counter() - t0)
        rebuild[k] = _stats(ts)
    # ---------------------------------------------------------------- output
    output = None
    out_key = next((k for k in keys if k.startswith("t1-on") and not k.endswith("nopp")), None)
    if protocol.output and out_key is not None:
        output = measure_output(sims[out_key], protocol.sample_repeats)
    # ---------------------------------------------------------------- summary per config
    result = {"name": state["name"], "source": state["source"], "particles": n,
              "load_average_start": load_start, "load_average_end": _loadavg(),
              "other_load_cpus": others, "discarded_rounds": gate.discarded,
              "quiet_wait_seconds": gate.waited, "kept_disturbed_rounds": gate.kept_disturbed,
              "allowed_other_load_cpus": gate.allowed,
              "box": list(state["box"]), "tiles": list(state["tiles"]),
              "seam_contacts": state.get("seam_contacts", 0), "tiling": state.get("tiling"),
              "settled": state.get("settled"), "split_error": split_error,
              "output": output, "configs": {}}
    for cfg in configs:
        k = cfg.key
        sim = sims[k]
        secs = np.asarray(runs[k]["seconds"])
        rates = n * protocol.steps / secs
        c = {"threads": sim.threads, "ledger": cfg.ledger, **build[k],
             "particle_steps_per_second": _stats(rates),
             "contact_steps_per_second": _stats(runs[k]["contact_steps"]),
             "ns_per_particle_step": 1e9 / float(np.median(rates)),
             "start": start_counts[k], "end": end_counts[k],
             "rebuilds_in_timed_runs": runs[k]["rebuilds"],
             "cpu_over_wall": _stats(runs[k]["cpu_over_wall"]),
             # with one thread all the work runs on the main thread: its CPU time is a cost
             # that other processes' load cannot inflate by preemption
             "particle_steps_per_cpu_second": (_stats(n * protocol.steps / np.asarray(runs[k]["main_thread_cpu_seconds"]))
                                               if sim.threads == 1 else None),
             "preemptions_per_second": _stats(runs[k]["preemptions_per_second"]),
             "rebuilds_after_construction": rebuilds_seen[k], "steps_taken": steps_taken[k],
             "rebuild_seconds": rebuild[k],
             "max_speed": float(np.sqrt((sim.P.velocity ** 2).sum(axis=1)).max()),
             "solver_bytes": solver_bytes(sim)}
        med_contacts = c["end"]["contacts"] + c["end"]["wall_contacts"]
        c["ns_per_contact_step"] = 1e9 / float(np.median(runs[k]["contact_steps"])) if med_contacts else None
        if split_error is None:
            sp = split[k]
            c["split"] = {"advance_step_seconds": float(np.median(sp["advance_step_seconds"])),
                          "passes": {p: float(np.median(v)) for p, v in sp["passes"].items()},
                          "timed_calls": len(sp["passes"]["contact_pass"])}
        result["configs"][k] = c
    del sims
    gc.collect()
    return result


def solver_bytes(sim) -> dict:
    """The bytes of a Simulation's arrays, by structure (particles, pairs, wall pairs, walls,
    work arrays) and in all: what one sphere costs in memory, apart from the interpreter and
    the compiled code."""
    out = {}
    for name in ("P", "C", "WP", "W", "K"):
        part = getattr(sim, name)
        out[name] = int(sum(getattr(part, f).nbytes for f in part._fields
                            if isinstance(getattr(part, f), np.ndarray)))
    out["total"] = int(sum(out.values()))
    return out


def measure_output(sim, sample_repeats: int = 64) -> dict:
    """Time ``RunWriter``: creation, sample() (amortised with its flush) and frame() [s]."""
    from dem_core.output import RunWriter

    _set_threads(sim)
    with tempfile.TemporaryDirectory(prefix="grainlab-bench-") as d:
        path = os.path.join(d, "bench.nc")
        t0 = time.perf_counter()
        w = RunWriter(path, sim, buffer=sample_repeats)
        t_create = time.perf_counter() - t0
        sim.advance(1)
        ts = time.perf_counter()
        for _ in range(sample_repeats):
            w.sample("run")
        w.flush()
        t_sample = (time.perf_counter() - ts) / sample_repeats
        t0 = time.perf_counter()
        sim.advance(1, record=True)
        t_record_step = time.perf_counter() - t0
        frames = []
        for _ in range(3):
            t0 = time.perf_counter()
            w.frame("run")
            frames.append(time.perf_counter() - t0)
        w.close()
        size = os.path.getsize(path)
    return {"create_seconds": t_create, "sample_seconds": t_sample,
            "frame_seconds": float(np.median(frames)), "record_step_seconds": t_record_step,
            "file_bytes": size, "samples_written": sample_repeats, "frames_written": 3}


# ---------------------------------------------------------------------------- compile probe
# the probe process starts with this snippet, so the import of dem_core (and numba) is timed
_PROBE_SNIPPET = ("import sys, time; t0 = time.perf_counter(); import dem_core.solver; "
                  "t = time.perf_counter() - t0; from lab.bench import _probe_main; "
                  "sys.exit(_probe_main(sys.argv[1], sys.argv[2], t))")


def _probe_main(job_path: str, out_path: str, t_import: float) -> int:
    with open(job_path) as fh:
        job = json.load(fh)
    res = compile_probe(job["state"], job["threads"], job.get("ledger", "on"), t_import)
    with open(out_path, "w") as fh:
        json.dump(res, fh)
    return 0


def compile_probe(state_path: str, threads: int, ledger: str = "on", t_import: float = 0.0) -> dict:
    """Time to the first step in this (fresh) process: import, construction, first advance."""
    state = load_state(state_path)
    t1 = time.perf_counter()
    sim = build_simulation(state, threads, ledger)
    t_construct = time.perf_counter() - t1
    t2 = time.perf_counter()
    sim.advance(1)
    t_first = time.perf_counter() - t2
    t3 = time.perf_counter()
    sim.advance(1)
    t_second = time.perf_counter() - t3
    return {"threads": sim.threads, "ledger": ledger, "import_seconds": t_import,
            "construct_seconds": t_construct, "compile_seconds": sim.compile_seconds,
            "first_advance_seconds": t_first, "second_advance_seconds": t_second,
            "time_to_first_step": t_import + t_construct + t_first,
            "particles": int(state["position"].shape[0])}


# ---------------------------------------------------------------------------- machine
def machine_info() -> dict:
    import llvmlite
    import numba

    info = {"cpu_model": platform.processor() or "unknown", "python": platform.python_version(),
            "platform": platform.platform(), "numpy": np.__version__, "numba": numba.__version__,
            "llvmlite": llvmlite.__version__, "os_cpu_count": os.cpu_count()}
    try:
        info["usable_cpus"] = len(os.sched_getaffinity(0))
    except AttributeError:
        info["usable_cpus"] = os.cpu_count()
    try:
        with open("/proc/cpuinfo") as fh:
            text = fh.read()
        first = text.split("\n\n")[0]
        fields = {}
        for line in first.splitlines():
            if ":" in line:
                a, b = line.split(":", 1)
                fields[a.strip()] = b.strip()
        info["cpu_model"] = fields.get("model name", info["cpu_model"])
        info["cpu_family_model_stepping"] = "/".join(fields.get(x, "?") for x in ("cpu family", "model", "stepping"))
        info["cpu_mhz"] = fields.get("cpu MHz")
        info["cache_size"] = fields.get("cache size")
        flags = set(fields.get("flags", "").split())
        info["simd"] = [f for f in ("sse4_2", "avx", "avx2", "fma", "avx512f", "avx512vl", "amx_tile") if f in flags]
        info["hypervisor"] = "hypervisor" in flags
        info["logical_cpus"] = text.count("processor\t:")
    except OSError:
        pass
    try:
        with open("/proc/meminfo") as fh:
            m = re.search(r"MemTotal:\s+(\d+) kB", fh.read())
        info["memory_gib"] = round(int(m.group(1)) / 2 ** 20, 1) if m else None
    except OSError:
        info["memory_gib"] = None
    info["load_average"] = list(os.getloadavg()) if hasattr(os, "getloadavg") else None
    return info


def solver_fingerprint() -> str:
    """A hash of the solver's sources (dem_core/**/*.py except this file): the checkout may be
    edited while a long benchmark runs, and each worker records the code it ran."""
    import hashlib

    h = hashlib.sha256()
    root = os.path.dirname(os.path.abspath(__file__))
    for d, _dirs, files in sorted(os.walk(root)):
        for f in sorted(files):
            if f.endswith(".py") and os.path.join(d, f) != os.path.abspath(__file__):
                h.update(os.path.relpath(os.path.join(d, f), root).encode())
                with open(os.path.join(d, f), "rb") as fh:
                    h.update(fh.read())
    return h.hexdigest()[:12]


def git_state() -> dict:
    def git(*a):
        try:
            return subprocess.run(["git", *a], cwd=repo_root(), capture_output=True, text=True,
                                  timeout=10).stdout
        except Exception:  # noqa: BLE001 - no git is fine
            return ""
    dirty = git("status", "--porcelain", "--", "dem_core")
    return {"revision": git("rev-parse", "--short", "HEAD").strip() or "unknown",
            "solver_files_modified": [ln[3:] for ln in dirty.splitlines() if len(ln) > 3]}


# ---------------------------------------------------------------------------- worker processes
def _job_state(job: dict) -> dict:
    """The state a job measures: the file, settled if asked, then tiled if asked."""
    st = load_state(job["state"])
    if job.get("settle"):
        st = settle_state(st, job["settle"])
    if job.get("tiles"):
        nx, ny = job["tiles"]
        st = tile_state(st, nx, ny, job.get("tiling", "mirror"))
    return st


def _worker_main(job_path: str, out_path: str) -> int:
    with open(job_path) as fh:
        job = json.load(fh)
    st = _job_state(job)
    configs = [Config(**c) for c in job["configs"]]
    proto = Protocol(**job["protocol"])
    fingerprint = solver_fingerprint()
    res = measure_state(st, configs, proto)
    res["solver_fingerprint"] = fingerprint
    res["dispatch_overhead_seconds"] = _dispatch_overhead()
    import numba

    res["threading_layer"] = numba.threading_layer() if any(c.threads > 1 for c in configs) else None
    try:
        import resource

        res["peak_rss_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    except ImportError:
        res["peak_rss_mib"] = None
    with open(out_path, "w") as fh:
        json.dump(res, fh)
    return 0


def _run_worker(job: dict, env_extra: dict, log) -> tuple:
    with tempfile.TemporaryDirectory(prefix="grainlab-bench-job-") as d:
        jp, op = os.path.join(d, "job.json"), os.path.join(d, "out.json")
        with open(jp, "w") as fh:
            json.dump(job, fh)
        env = dict(os.environ)
        env.update(env_extra)
        import resource

        b0 = _machine_busy()
        ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        cmd = ([sys.executable, "-c", _PROBE_SNIPPET, jp, op] if job["kind"] == "probe"
               else [sys.executable, "-m", "lab.bench", "worker", jp, op])
        proc = subprocess.run(cmd, env=env,
                              cwd=repo_root(), stdout=sys.stderr, stderr=sys.stderr)
        wall = time.perf_counter() - t0
        ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        b1 = _machine_busy()
        if proc.returncode != 0:
            raise RuntimeError(f"benchmark worker failed (exit {proc.returncode}) on job {job}")
        with open(op) as fh:
            res = json.load(fh)
        if b0 and b1:
            child = (ru1.ru_utime + ru1.ru_stime) - (ru0.ru_utime + ru0.ru_stime)
            res["other_load_cpus_whole_process"] = max(0.0, (b1[0] - b0[0] - child) / wall)
        return res, wall


@dataclass
class BenchOptions:
    states: list = field(default_factory=list)        # state files; empty: the reference files
    tiled: list = field(default_factory=lambda: [100000])   # target particle counts by tiling
    settle: int = SETTLE_STEPS            # settled copies of the reference packings (0: none), 1 thread
    tiling: str = "mirror"                # "mirror" | "shift" (see tile_state)
    threads: list = field(default_factory=lambda: [1, 2])
    ledger: list = field(default_factory=lambda: ["on", "off"])
    particle_energy_split: bool = True    # an extra 1-thread "on-nopp" config on dense_11700
    compile_probe: bool = True
    protocol: Protocol = field(default_factory=Protocol)
    large_protocol: Protocol | None = None   # protocol for states above 500,000 particles
    large_ledger: list | None = None         # ledger modes for those states (default: ledger)
    out_dir: str | None = None
    in_process: bool = False              # run states in this process (tests)
    patience: float = 0.0                 # seconds the whole run may spend waiting for quiet windows
    threading_layer: str | None = None    # NUMBA_THREADING_LAYER of the workers (None: Numba's choice)
    skip_when_busy: bool = False          # leave out workers the machine cannot host once patience is spent
    command: str = "grainlab bench"


# keys of a worker's result that describe the state (the rest describes the worker's run)
_STATE_KEYS = ("name", "source", "particles", "box", "tiles", "seam_contacts", "tiling",
               "settled", "split_error", "output", "configs")


def run_benchmark(opts: BenchOptions, log=None) -> dict:
    """Run everything, write ``bench.json`` and ``README.md`` into ``opts.out_dir``; returns the result."""
    log = log or (lambda msg: print(msg, file=sys.stderr, flush=True))
    t_start = time.perf_counter()
    states = list(opts.states)
    ref = reference_dir()
    if not states:
        if ref is None:
            raise FileNotFoundError("no reference packings found: set GRAINLAB_BENCH_DATA to the folder "
                                    f"holding {REFERENCE_FILES} or pass --state FILE")
        states = [os.path.join(ref, f) for f in REFERENCE_FILES]
    states = [os.path.abspath(s) for s in states]
    tile_src = None
    if opts.tiled:
        cand = [s for s in states if os.path.basename(s) == TILE_SOURCE]
        tile_src = cand[0] if cand else (os.path.join(ref, TILE_SOURCE) if ref else states[-1])
    max_threads = max(opts.threads)
    env = {"NUMBA_NUM_THREADS": str(max(max_threads, int(os.environ.get("NUMBA_NUM_THREADS", "0") or 0)))}
    if opts.threading_layer:
        env["NUMBA_THREADING_LAYER"] = opts.threading_layer
    jobs = []
    for s in states:
        jobs.append({"state": s, "tiles": None})
    for target in opts.tiled:
        n_src = sum(1 for _ in _data_rows(tile_src))
        jobs.append({"state": tile_src, "tiles": list(tiles_for(int(target), n_src)), "target": int(target)})
    if opts.settle and 1 not in opts.threads:
        log(f"grainlab bench: --settle {opts.settle} ignored: the settled copies are timed with "
            "1 thread, and --threads has no 1")
    if opts.settle and 1 in opts.threads:
        # the same sizes at (nearly) the same contact density: see settle_state
        for s in states:
            if os.path.basename(s) in REFERENCE_FILES:
                jobs.append({"state": s, "tiles": None, "settle": int(opts.settle)})
        for target in opts.tiled:
            # only the reference tile source, and not the million-particle state
            if int(target) > 500000 or os.path.basename(tile_src) != TILE_SOURCE:
                continue
            n_src = sum(1 for _ in _data_rows(tile_src))
            jobs.append({"state": tile_src, "tiles": list(tiles_for(int(target), n_src)),
                         "target": int(target), "settle": int(opts.settle)})
    # plan: per state, one worker per thread count (the ledger modes of one thread count are
    # interleaved in lockstep; a 1-thread run never shares its process with a thread pool).
    # All 1-thread workers run first: a busy machine can spare one core more often than two.
    plans = []
    for job in jobs:
        name = os.path.splitext(os.path.basename(job["state"]))[0]
        n_est = (sum(1 for _ in _data_rows(job["state"])) * (job["tiles"][0] * job["tiles"][1] if job["tiles"] else 1))
        large = n_est > 500000
        proto = opts.large_protocol if (large and opts.large_protocol is not None) else opts.protocol
        modes = opts.large_ledger if (large and opts.large_ledger) else opts.ledger
        label = name + (f"_settled{job['settle']}" if job.get("settle") else "")
        if job["tiles"]:
            label += f"_{opts.tiling}{job['tiles'][0]}x{job['tiles'][1]}"
        groups = []
        for t in ([1] if job.get("settle") else opts.threads):
            configs = [Config(t, led) for led in modes]
            if (t == 1 and opts.particle_energy_split and name == ACCEPTANCE_STATE
                    and not job["tiles"] and not job.get("settle") and "on" in modes):
                configs.append(Config(1, "on-nopp"))
            groups.append((t, configs))
        plans.append({"job": job, "name": name, "label": label, "n_est": n_est, "proto": proto,
                      "groups": groups, "merged": None, "not_measured": []})
    waited_total = 0.0
    tasks = sorted(((t, k) for k, pl in enumerate(plans) for t, _c in pl["groups"]), key=lambda x: x[0])
    for t, k in tasks:
        pl = plans[k]
        job, proto = pl["job"], pl["proto"]
        configs = dict(pl["groups"])[t]
        log(f"grainlab bench: {pl['label']} (~{pl['n_est']} particles), {t} thread(s): "
            f"{[c.key for c in configs]}")
        left = max(0.0, opts.patience - waited_total)
        allowed = max(proto.max_other_load, _cpus() - t + 0.1)
        quiet = wait_quiet(min(60.0, left), log, allowed) if (left > 0 or opts.skip_when_busy) else None
        waited_total += quiet["waited_seconds"] if quiet else 0.0
        left = max(0.0, opts.patience - waited_total)
        busy_now = quiet.get("other_load_cpus") if quiet else None
        if opts.skip_when_busy and left <= 0 and busy_now is not None and busy_now > allowed:
            reason = (f"other processes used {busy_now:.2f} CPUs (more than the {allowed:.2f} that "
                      f"{t} thread{'s' if t > 1 else ''} leave free) and the patience is spent")
            log(f"  not measured: {reason}")
            pl["not_measured"].append({"threads": t, "configs": [c.key for c in configs], "reason": reason})
            continue
        proto_w = Protocol(**dict(asdict(proto), max_wait_total=left, abort_when_busy=opts.skip_when_busy))
        if opts.in_process:
            st = _job_state(dict(job, tiling=opts.tiling))
            t0 = time.perf_counter()
            res = measure_state(st, configs, proto_w, log)
            res["dispatch_overhead_seconds"] = _dispatch_overhead()
            res["threading_layer"] = None
            res["peak_rss_mib"] = None
            wall = time.perf_counter() - t0
        else:
            job_full = {"kind": "state", "state": job["state"], "tiles": job["tiles"], "tiling": opts.tiling,
                        "settle": job.get("settle"), "configs": [asdict(c) for c in configs],
                        "protocol": asdict(proto_w)}
            res, wall = _run_worker(job_full, dict(env, NUMBA_NUM_THREADS=str(t)), log)
        res["worker_seconds"] = wall
        res["wait_quiet"] = quiet
        waited_total += res.get("quiet_wait_seconds", 0.0)
        res["threads"] = t
        if res.get("not_measured"):
            pl["not_measured"].append(dict(res.pop("not_measured"), threads=t))
        worker = {key: res.pop(key) for key in list(res) if key not in _STATE_KEYS}
        merged = pl["merged"]
        if merged is None:
            merged = pl["merged"] = dict(res, configs={}, workers=[])
        merged["configs"].update(res["configs"])
        if merged.get("output") is None:
            merged["output"] = res.get("output")
        if res.get("split_error") and not merged.get("split_error"):
            merged["split_error"] = res["split_error"]
        merged["workers"].append(worker)
    results = []
    for pl in plans:
        job, merged = pl["job"], pl["merged"]
        if merged is None:                       # nothing measured for this state
            merged = {"name": pl["label"], "source": job["state"], "particles": pl["n_est"], "box": None,
                      "tiles": job["tiles"] or [1, 1], "seam_contacts": None,
                      "tiling": opts.tiling if job["tiles"] else None,
                      "settled": job.get("settle"), "split_error": None,
                      "output": None, "configs": {}, "workers": []}
        # configurations in a fixed order (threads, then ledger mode as requested)
        order = [c.key for _t, cs in pl["groups"] for c in cs]
        merged["configs"] = {key: merged["configs"][key] for key in order if key in merged["configs"]}
        merged["not_measured"] = pl["not_measured"]
        merged["protocol"] = asdict(pl["proto"])
        merged["worker_seconds"] = sum(w["worker_seconds"] for w in merged["workers"])
        merged["dispatch_overhead_seconds"] = (merged["workers"][0].get("dispatch_overhead_seconds")
                                               if merged["workers"] else None)
        merged["threading_layer"] = next((w["threading_layer"] for w in merged["workers"]
                                          if w.get("threading_layer")), None)
        if job.get("target"):
            merged["target_particles"] = job["target"]
        results.append(merged)
    probes = []
    if opts.compile_probe and not opts.in_process:
        probe_state = next((s for s in states if os.path.basename(s) == REFERENCE_FILES[0]), states[0])
        left = max(0.0, opts.patience - waited_total)
        if left > 0:
            waited_total += wait_quiet(min(60.0, left), log)["waited_seconds"]
        for t in opts.threads:
            with tempfile.TemporaryDirectory(prefix="grainlab-bench-cache-") as cache:
                for label in ("cold", "warm"):
                    job = {"kind": "probe", "state": probe_state, "threads": t, "ledger": "on"}
                    res, wall = _run_worker(job, dict(env, NUMBA_CACHE_DIR=cache), log)
                    res["cache"] = label
                    res["process_seconds"] = wall
                    probes.append(res)
                    log(f"  compile probe threads={t} {label} cache: first step after "
                        f"{res['time_to_first_step']:.1f} s (process {wall:.1f} s)")
    out = {"schema": "grainlab-bench/1", "command": opts.command,
           "generated": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
           "git": git_state(), "machine": machine_info(),
           "scene": {"radius": RADIUS, "density": DENSITY, "shear_modulus": SHEAR_MODULUS,
                     "poisson_ratio": POISSON, "friction": FRICTION, "restitution": RESTITUTION,
                     "tangential": "mindlin", "dt": DT, "gravity": list(GRAVITY),
                     "walls": "6 walls of the box, steel with the spheres' elastic constants"},
           "acceptance": {"targets": ACCEPTANCE, "liggghts_3_8": LIGGGHTS, "state": ACCEPTANCE_STATE},
           "output_cadence": OUTPUT_CADENCE, "states": results, "compile_probes": probes}
    prints = sorted({w.get("solver_fingerprint") for st in results for w in st.get("workers", [])
                     if w.get("solver_fingerprint")})
    out["solver_fingerprints"] = prints
    out["quiet_wait_seconds"] = waited_total
    out["patience_seconds"] = opts.patience
    out["summary"] = summarize(out)
    out["total_seconds"] = time.perf_counter() - t_start
    md = render_markdown(out)
    out_dir = opts.out_dir or os.path.join(repo_root(), "reports", "bench")
    os.makedirs(out_dir, exist_ok=True)
    with open(os.path.join(out_dir, "bench.json"), "w") as fh:
        json.dump(out, fh, indent=1)
        fh.write("\n")
    with open(os.path.join(out_dir, "README.md"), "w") as fh:
        fh.write(md)
    out["markdown"] = md
    return out


def _data_rows(path):
    with open(path) as fh:
        for line in fh:
            s = line.strip()
            if s and not s.startswith("#") and (s[0].isdigit() or s[0] in "+-."):
                yield s


# ---------------------------------------------------------------------------- summary and report
def _split_table(state: dict, key: str, cadence: dict) -> dict | None:
    """Per-step split of configuration ``key`` [s per step] and shares of its measured step."""
    cfgs = state["configs"]
    c = cfgs.get(key)
    if c is None or "split" not in c:
        return None
    sp = c["split"]
    p = sp["passes"]
    step = sp["advance_step_seconds"]
    contact = p["contact_pass"]
    threads = c["threads"]
    off = cfgs.get(f"t{threads}-off")
    if c["ledger"] == "off":
        forces, ledger = contact, 0.0
    elif off and "split" in off:
        forces = off["split"]["passes"]["contact_pass"]
        ledger = contact - forces
    else:                                          # no ledger-off run to subtract
        forces = ledger = None
    steps_run = max(c["steps_taken"], 1)
    nreb = c["rebuilds_after_construction"]
    per_rebuild = c["rebuild_seconds"]["median"]
    interval = steps_run / nreb if nreb else None
    detection = per_rebuild / interval if interval else per_rebuild / steps_run
    integration = p["opening_kick_drift"] + p["closing_kick"]
    reduction = p["reduce_chunks"]
    other = step - contact - integration - reduction   # wall loads, servo, Verlet test, watchdog
    out = state.get("output")
    output = 0.0
    if out:
        output = (out["sample_seconds"] / cadence["sample_every"]
                  + out["frame_seconds"] / cadence["frame_every"])
    return {"step": step, "detection": detection, "detection_is_bound": not nreb,
            "rebuild_interval_steps": interval, "rebuild_seconds": per_rebuild,
            "contact_pass": contact, "forces": forces, "ledger": ledger, "integration": integration,
            "reduction": reduction, "other": other, "output": output}


def summarize(out: dict) -> dict:
    states = out["states"]
    acc = next((s for s in states if s["name"] == ACCEPTANCE_STATE), None)
    summ = {}

    def mps(s, key):
        c = s["configs"].get(key)
        return c["particle_steps_per_second"]["median"] / 1e6 if c else None

    if acc:
        summ["one_thread_mps"] = mps(acc, "t1-on")
        summ["two_thread_mps"] = mps(acc, "t2-on")
        for t in (1, 2):
            on, off = mps(acc, f"t{t}-on"), mps(acc, f"t{t}-off")
            if on and off:
                summ[f"ledger_overhead_t{t}"] = off / on - 1.0            # extra time per step
                summ[f"ledger_throughput_loss_t{t}"] = 1.0 - on / off
    def ratios(metric, subset):
        table = {}
        for key in sorted({k for s in subset for k in s["configs"]}):
            pts = [(s["particles"], s["configs"][key][metric]) for s in subset
                   if key in s["configs"] and s["configs"][key][metric]]
            if len(pts) >= 2:
                costs = [c for _n, c in pts]
                table[key] = {"points": pts, "ratio_max_min": max(costs) / min(costs)}
        return table

    raw = [s for s in states if not s.get("settled")]
    summ["scaling"] = ratios("ns_per_particle_step", raw)
    summ["scaling_ratio"] = summ["scaling"].get("t1-on", {}).get("ratio_max_min")
    summ["scaling_per_contact"] = ratios("ns_per_contact_step", raw)
    # the same local structure at every N: the acceptance packing and its tiled copies
    same = [s for s in raw if s["name"].startswith(ACCEPTANCE_STATE)]
    summ["scaling_same_structure"] = ratios("ns_per_particle_step", same)
    # the same sizes at (nearly) the same contact density: the settled copies
    settled = [s for s in states if s.get("settled")]
    summ["scaling_settled"] = ratios("ns_per_particle_step", settled)
    summ["scaling_settled_ratio"] = summ["scaling_settled"].get("t1-on", {}).get("ratio_max_min")
    return summ


def _fmt(x, nd=2, unit=""):
    if x is None:
        return "n/a"
    return f"{x:.{nd}f}{unit}"


def _verdict(ok):
    return "n/a" if ok is None else ("PASS" if ok else "FAIL")


def render_markdown(out: dict) -> str:
    m = out["machine"]
    s = out["summary"]
    t = ACCEPTANCE
    lines = [
        "# grainlab throughput benchmark",
        "",
        f"Regenerate with: `{out['command']}` (from the repository root; it rewrites "
        "`reports/bench/bench.json` and this file). How the solver reached these figures, what was "
        "tried and not kept, where a step's time goes: [`notes.md`](notes.md) (written by hand, kept "
        "across regenerations).",
        "",
        f"Generated {out['generated']} at git `{out['git']['revision']}`"
        + (f" with uncommitted changes under dem_core/ ({', '.join(out['git']['solver_files_modified'])})"
           if out["git"]["solver_files_modified"] else "")
        + (f"; WARNING: the solver sources changed during the run (fingerprints "
           f"{', '.join(out['solver_fingerprints'])}), so the workers did not all time the same code"
           if len(out.get("solver_fingerprints", [])) > 1 else
           (f"; solver source fingerprint {out['solver_fingerprints'][0]}" if out.get("solver_fingerprints") else ""))
        + f"; total benchmark runtime {out['total_seconds']:.0f} s, of which "
        f"{out.get('quiet_wait_seconds', 0):.0f} s waiting for other processes to leave the CPUs.",
        "",
        "## Machine",
        "",
        "| CPU | cores (usable) | memory | numba | numpy | llvmlite | Python | load average at start |",
        "|---|---|---|---|---|---|---|---|",
        f"| {m.get('cpu_model')} (family/model/stepping {m.get('cpu_family_model_stepping', '?')}, "
        f"{'VM, ' if m.get('hypervisor') else ''}{' '.join(m.get('simd', []))}) | "
        f"{m.get('logical_cpus', m.get('os_cpu_count'))} ({m.get('usable_cpus')}) | {m.get('memory_gib')} GiB | "
        f"{m['numba']} | {m['numpy']} | {m['llvmlite']} | {m['python']} | "
        f"{', '.join(f'{x:.2f}' for x in (m.get('load_average') or []))} |",
        "",
        "The machine may be shared and its timings noisy: every figure is a median of repeated runs; "
        "ledger on/off ratios compare configurations advanced in lockstep in one process (same state, "
        "same epoch of load); rounds disturbed by other processes are rerun (see Throughput).",
        "",
        f"## Acceptance ({ACCEPTANCE_STATE}, ledger on)",
        "",
        "| figure | target | measured | LIGGGHTS 3.8 (no energy ledger) | verdict |",
        "|---|---|---|---|---|",
    ]
    one, two = s.get("one_thread_mps"), s.get("two_thread_mps")
    acc_state = next((x for x in out["states"] if x["name"] == ACCEPTANCE_STATE), {})
    skipped = {nm["threads"] for nm in acc_state.get("not_measured", [])}

    def measured(v, threads, nd=2, unit=""):
        return "not measured (machine busy)" if v is None and threads in skipped else _fmt(v, nd, unit)
    lo1, hi1 = LIGGGHTS["one_thread_mps"]
    lo2, hi2 = LIGGGHTS["two_thread_mps"]
    lines.append(f"| 1 thread, M particle-steps/s | >= {t['one_thread_mps']:.0f} | {measured(one, 1)} | {lo1}-{hi1} | "
                 f"{_verdict(None if one is None else one >= t['one_thread_mps'])} |")
    lines.append(f"| 2 threads, M particle-steps/s | >= {t['two_thread_mps']:.0f} | {measured(two, 2)} | {lo2}-{hi2} | "
                 f"{_verdict(None if two is None else two >= t['two_thread_mps'])} |")
    for th in (1, 2):
        ov = s.get(f"ledger_overhead_t{th}")
        loss = s.get(f"ledger_throughput_loss_t{th}")
        lines.append(f"| ledger overhead, {th} thread{'s' if th > 1 else ''} (t_on / t_off - 1; "
                     f"throughput loss 1 - r_on / r_off in brackets) | <= {t['ledger_overhead'] * 100:.0f} % | "
                     f"{measured(None if ov is None else ov * 100, th, 1, ' %')} ({_fmt(None if loss is None else loss * 100, 1, ' %')}) | - | "
                     f"{_verdict(None if ov is None else ov <= t['ledger_overhead'])} |")
    sr = s.get("scaling_ratio")
    npts = s.get("scaling", {}).get("t1-on", {}).get("points", [])
    lines.append(f"| cost per particle-step, max/min over N = {', '.join(f'{n:,}' for n, _ in npts) or 'n/a'} "
                 f"(1 thread, ledger on) | <= {t['scaling_ratio']} | {_fmt(sr)} | - | "
                 f"{_verdict(None if sr is None else sr <= t['scaling_ratio'])} |")
    ssr = s.get("scaling_settled_ratio")
    spts = s.get("scaling_settled", {}).get("t1-on", {}).get("points", [])
    settle_steps = next((x["settled"] for x in out["states"] if x.get("settled")), None)
    if spts:
        lines.append(f"| the same at nearly equal contact density: the reference packings settled "
                     f"{settle_steps:,} steps first, at N = {', '.join(f'{n:,}' for n, _ in spts)} "
                     f"(1 thread, ledger on; see Scaling) | <= {t['scaling_ratio']} | {_fmt(ssr)} | - | "
                     f"{_verdict(None if ssr is None else ssr <= t['scaling_ratio'])} |")
    # ---------------------------------------------------------------- throughput
    lines += ["", "## Throughput", "",
              "Median (min-max) of the timed `advance()` calls. Contacts are counted at the sample "
              "step that ends each call (`energies()['contacts'] + ['wall_contacts']`); "
              "\"contacts/particle\" counts each contact once, Z = (2 pair + wall contacts) / N; "
              "Verlet pairs are the half-list pairs (i < j) per particle. Start and end refer to "
              "the first and last timed call (the packing is still settling, so contacts grow). "
              "CPU/wall (CPU seconds of all the process's threads per wall second; ~1 or ~threads when "
              "undisturbed, less when other work takes the cores) and involuntary context switches "
              "per second show how much the machine's load disturbed each configuration; with one "
              "thread, the rate per CPU second of the main thread is a cost that preemption by other "
              "processes does not inflate (shared caches and memory bandwidth still can).",
              "",
              "| state | N | threads | ledger | M particle-steps/s | M contact-steps/s | ns / particle-step "
              "| ns / contact-step | contacts/particle (start -> end) | Z | Verlet pairs/particle "
              "| rebuilds in timed runs | CPU/wall | preemptions/s | M particle-steps per CPU s (1 thread) |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for st in out["states"]:
        for key, c in st["configs"].items():
            r = c["particle_steps_per_second"]
            cs = c["contact_steps_per_second"]
            lines.append(
                f"| {st['name']} | {st['particles']:,} | {c['threads']} | {c['ledger']} | "
                f"{r['median'] / 1e6:.2f} ({r['min'] / 1e6:.2f}-{r['max'] / 1e6:.2f}) | "
                f"{cs['median'] / 1e6:.2f} | {c['ns_per_particle_step']:.0f} | "
                f"{_fmt(c['ns_per_contact_step'], 0)} | "
                f"{c['start']['contacts_per_particle']:.2f} -> {c['end']['contacts_per_particle']:.2f} | "
                f"{c['end']['coordination']:.2f} | {c['end']['verlet_pairs_per_particle']:.2f} | "
                f"{c['rebuilds_in_timed_runs']} | {c['cpu_over_wall']['median']:.2f} | "
                f"{c['preemptions_per_second']['median']:.0f} | "
                f"{_fmt(c['particle_steps_per_cpu_second']['median'] / 1e6 if c['particle_steps_per_cpu_second'] else None)} |")
        for nm in st.get("not_measured", []):
            lines.append(f"| {st['name']} | {st['particles']:,} | {nm['threads']} | "
                         f"{', '.join(k.split('-', 1)[1] for k in nm['configs'])} | not measured: {nm['reason']} "
                         "| | | | | | | | | | |")
    lines += ["", "Each state runs in one worker process per thread count. Other processes during each "
              "worker's timed runs (CPUs they kept busy: machine busy time from /proc/stat minus this "
              "benchmark's; a round of timed calls or a split block during which they used more CPUs "
              "than the worker's threads leave free (at least 0.3) is discarded and rerun after waiting "
              "for the CPUs to clear, within the run's patience), and the load average at start -> end:", ""]
    for st in out["states"]:
        for w in st.get("workers", []):
            lines.append(
                f"* {st['name']}, {w.get('threads')} thread{'s' if w.get('threads', 1) > 1 else ''}: "
                f"{_fmt(w.get('other_load_cpus'))} CPUs used by others; "
                f"{w.get('discarded_rounds', 0)} disturbed rounds discarded and rerun, "
                f"{w.get('kept_disturbed_rounds', 0)} disturbed rounds kept; load "
                f"{'/'.join(f'{x:.1f}' for x in w.get('load_average_start') or [])} -> "
                f"{'/'.join(f'{x:.1f}' for x in w.get('load_average_end') or [])}")
    # ---------------------------------------------------------------- split
    cad = out["output_cadence"]
    lines += ["", "## Time split of one step", "",
              "Per step, in microseconds and in % of the step measured by `advance()` in the same "
              "blocks. The step loop's compiled passes are timed one by one on the live state "
              "(snapshot, repeated calls with the loop's own arguments, restore). "
              "forces = contact pass with the ledger off; ledger = contact pass ledger on minus "
              "ledger off (same state, same threads); integration = opening kick-drift + closing "
              "kick; chunk reduction = `reduce_chunks` (2 threads); other = step - contact pass - "
              "integration - reduction (wall loads, servo, Verlet test, watchdog; it carries the "
              "noise of the difference); detection = `_rebuild()` per call, amortised over the "
              "observed rebuild interval (an upper bound, marked <=, when no rebuild happened after "
              "construction); output = `RunWriter.sample()` every "
              f"{cad['sample_every']:,} steps and `frame()` every {cad['frame_every']:,} steps "
              "(the `grainlab run` default of 500 samples and 10 frames for a 1e6-step run).",
              "",
              "| state | threads | ledger | step (advance) | detection | contact pass = forces + ledger "
              "| forces | ledger | integration | chunk reduction | other | output "
              "| rebuild: per call = steps; interval |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for st in out["states"]:
        if st.get("split_error"):
            lines.append(f"| {st['name']} | split unavailable: {st['split_error'].splitlines()[0]} "
                         "| | | | | | | | | | | |")
            continue
        for key, c in st["configs"].items():
            row = _split_table(st, key, cad)
            if row is None:
                continue
            step = row["step"]

            def cell(v, bound=False):
                if v is None:
                    return "n/a"
                return f"{'<= ' if bound else ''}{v * 1e6:.1f} ({v / step * 100:.1f} %)"
            interval = (f"{row['rebuild_interval_steps']:,.0f} steps" if row["rebuild_interval_steps"]
                        else f"> {c['steps_taken']:,} steps")
            lines.append(
                f"| {st['name']} | {c['threads']} | {c['ledger']} | {step * 1e6:.1f} | "
                f"{cell(row['detection'], row['detection_is_bound'])} | {cell(row['contact_pass'])} | "
                f"{cell(row['forces'])} | "
                f"{cell(row['ledger']) if c['ledger'] != 'off' else '-'} | {cell(row['integration'])} | "
                f"{cell(row['reduction']) if c['threads'] > 1 else '-'} | {cell(row['other'])} | "
                f"{cell(row['output']) if st.get('output') else 'n/a'} | "
                f"{row['rebuild_seconds'] * 1e3:.2f} ms = {row['rebuild_seconds'] / step:.0f} steps; {interval} |")
    acc = next((x for x in out["states"] if x["name"] == ACCEPTANCE_STATE), None)
    if acc and all(k in acc["configs"] and "split" in acc["configs"][k] for k in ("t1-on", "t1-on-nopp", "t1-off")):
        on = acc["configs"]["t1-on"]["split"]["passes"]["contact_pass"]
        nopp = acc["configs"]["t1-on-nopp"]["split"]["passes"]["contact_pass"]
        off = acc["configs"]["t1-off"]["split"]["passes"]["contact_pass"]
        lines += ["", f"Ledger cost inside the contact pass ({ACCEPTANCE_STATE}, 1 thread): "
                  f"off {off * 1e6:.0f} us, on without per-particle shares {nopp * 1e6:.0f} us "
                  f"(+{(nopp - off) / off * 100:.0f} %: work increments and the wider history rows), "
                  f"on {on * 1e6:.0f} us (+{(on - nopp) / off * 100:.0f} % more: per-particle "
                  "dissipation shares for the energy maps)."]
    outs = [(st["name"], st["output"]) for st in out["states"] if st.get("output")]
    if outs:
        lines += ["", "Output per call (1 thread, ledger on): " + "; ".join(
            f"{name}: sample {o['sample_seconds'] * 1e3:.2f} ms, frame {o['frame_seconds'] * 1e3:.0f} ms, "
            f"writer creation {o['create_seconds'] * 1e3:.0f} ms" for name, o in outs) + "."]
    # ---------------------------------------------------------------- scaling
    lines += ["", "## Scaling (cost per particle-step)", "",
              "| configuration | " + " | ".join(f"N = {n:,}" for n in sorted({st['particles'] for st in out['states']}))
              + " | max/min | target |",
              "|---|" + "---|" * (len({st['particles'] for st in out['states']}) + 2)]
    sizes = sorted({st["particles"] for st in out["states"]})
    for label, table, unit in (("per particle-step", s.get("scaling", {}), ""),
                               ("per particle-step, same structure (the 11,700 packing and its tiles)",
                                s.get("scaling_same_structure", {}), ""),
                               ("per contact-step", s.get("scaling_per_contact", {}), ""),
                               ("per particle-step, reference packings settled first (nearly equal "
                                "contact density)", s.get("scaling_settled", {}), "")):
        for key, sc in table.items():
            by_n = dict((n, c) for n, c in sc["points"])
            target = ("<= 1.5" if (key == "t1-on" and (table is s.get("scaling")
                                                       or table is s.get("scaling_settled"))) else "")
            lines.append(f"| {key}, {label} | " + " | ".join(_fmt(by_n.get(n), 0, " ns") for n in sizes)
                         + f" | {sc['ratio_max_min']:.2f} | {target} |")
    lines += ["", "Contacts per particle differ between the states (see Throughput: the reference "
              "packings are not at rest under the benchmark's contact law and their contact numbers "
              "drift during the run), so the per-particle cost mixes size effects with contact "
              "density; the same-structure"
              + (", per-contact and settled rows separate the two. The settled rows time copies of the "
                 "reference packings that first ran the benchmark's own law for a fixed number of "
                 "steps (1 thread, ledger off; `--settle`), after which both hold nearly the same "
                 "number of contacts per particle (Throughput, *_settled* states)"
                 + ("; the large settled state is the settled 11,700 packing tiled."
                    if any(x.get("settled") and x["tiles"] != [1, 1] for x in out["states"]) else ".")
                 if s.get("scaling_settled") else " and per-contact rows separate the two.")]
    # ---------------------------------------------------------------- memory
    mem = []
    for st in out["states"]:
        n = st.get("particles") or 0
        for k, c in st.get("configs", {}).items():
            sb = c.get("solver_bytes")
            if sb and n:
                mem.append(f"| {st['name']} | {n:,} | {k} | {sb['total'] / 2 ** 20:.1f} | {sb['total'] / n:.0f} | "
                           + " | ".join(f"{sb[x] / n:.0f}" for x in ("P", "C", "WP", "W", "K")) + " |")
    rss = []
    for st in out["states"]:
        for w in st.get("workers", []):
            if w.get("peak_rss_mib"):
                built = sum(1 for c in st.get("configs", {}).values()
                            if c.get("requested_threads", c.get("threads")) == w.get("threads"))
                rss.append(f"{st['name']} ({w.get('threads', '?')} thread(s), {built} "
                           f"simulation(s) built): {w['peak_rss_mib']:.0f} MiB")
    if mem or rss:
        lines += ["", "## Memory", ""]
        if mem:
            lines += ["The arrays of one `Simulation` at the end of its timed runs (`solver_bytes`: particles P, "
                      "the Verlet pairs with their contact history C, the wall pairs WP, the walls W and the "
                      "per-thread work arrays K), in bytes per sphere:", "",
                      "| state | N | configuration | MiB | bytes / sphere | P | C | WP | W | K |",
                      "|---|---|---|---|---|---|---|---|---|---|"] + mem + [""]
        if rss:
            lines += ["Peak resident memory of each worker process (interpreter, Numba and its compiled code, the "
                      "state file, every simulation it built): " + "; ".join(rss) + "."]
    # ---------------------------------------------------------------- compile
    # the settled copies are left out: their worker compiled the ledger-off loop while settling
    compiled = [st for st in out["states"] if not st.get("settled")]
    all_keys = []
    for st in compiled:
        all_keys += [k for k in st["configs"] if k not in all_keys]
    lines += ["", "## Compile time", "",
              "`Simulation.compile_seconds` (construction: rebuild, first forces and the compile of "
              "the step loop) of each configuration, in the order built in each worker process "
              "(later configurations reuse the leaf kernels compiled or loaded by earlier ones; the "
              "composed contact pass and step loop are never cached on disk; the settled copies "
              "are not listed, their worker compiled the ledger-off loop while settling):", "",
              "| state | " + " | ".join(all_keys) + " |",
              "|---|" + "---|" * len(all_keys)]
    for st in compiled:
        lines.append(f"| {st['name']} | " + " | ".join(
            f"{st['configs'][k]['compile_seconds']:.1f} s" if k in st["configs"] else "-"
            for k in all_keys) + " |")
    if out["compile_probes"]:
        lines += ["", "Time to the first step in a fresh process (probe on "
                  f"{os.path.basename(out['states'][0]['source'])}, ledger on), with an empty "
                  "Numba cache (`NUMBA_CACHE_DIR` a new directory) and then with that cache warm:", "",
                  "| threads | cache | import | construct (compile_seconds) | first advance(1) | time to first step "
                  "| process wall | other processes (CPUs) |",
                  "|---|---|---|---|---|---|---|---|"]
        for p in out["compile_probes"]:
            lines.append(f"| {p['threads']} | {p['cache']} | {p['import_seconds']:.2f} s | "
                         f"{p['construct_seconds']:.1f} s ({p['compile_seconds']:.1f} s) | "
                         f"{p['first_advance_seconds'] * 1e3:.1f} ms | {p['time_to_first_step']:.1f} s | "
                         f"{p['process_seconds']:.1f} s | {_fmt(p.get('other_load_cpus_whole_process'))} |")
    # ---------------------------------------------------------------- method
    proto = out["states"][0]["protocol"]
    tiled = [st for st in out["states"] if st["tiles"] != [1, 1]]
    lines += ["", "## Method", "",
              f"* Scene: spheres R = {RADIUS * 1e3:.3f} mm, rho = {DENSITY:.0f} kg/m^3, G = {SHEAR_MODULUS / 1e9:.0f} GPa, "
              f"nu = {POISSON}; 6 steel walls of the box with the same elastic constants; mu = {FRICTION} on spheres "
              f"and walls, e = {RESTITUTION}, tangential = mindlin, gravity 9.81 m/s^2 down, dt = {DT:g} s "
              "(fixed).",
              f"* Protocol per state and thread count: the ledger modes are built in one fresh worker process, "
              f"warmed up {proto['warmup']} steps, then {proto['repeats']} timed `advance({proto['steps']})` calls "
              "per configuration in a rotating order (lockstep); then "
              f"{proto['split_blocks']} blocks of `advance({proto['split_steps']})` (timed) + "
              f"{proto['split_steps']} timed calls of each pass; then {proto['rebuild_repeats']} timed `_rebuild()` calls.",
              "* Threads: `Simulation(threads=t)` in a worker with `NUMBA_NUM_THREADS=t`; Numba threading layer: "
              f"{', '.join(sorted({str(st.get('threading_layer')) for st in out['states'] if st.get('threading_layer')})) or 'n/a'}. "
              "Ledger off = `Simulation(ledger=False, "
              "particle_energy=False)`; on = the defaults (ledger and per-particle shares); on-nopp = "
              "ledger on, per-particle shares off.",
              "* Large states: the 11,700-particle packing tiled nx x ny times in x and y, copy (kx, ky) "
              "shifted by (kx 60 mm, ky 60 mm, 0) with its velocities and spins, the box enlarged to "
              "(nx 60 mm, ny 60 mm, H) with its six walls. "
              + ("Mirror tiling (the default): copies with odd kx are reflected in x and copies with odd ky in y "
                 "(positions, velocities, spins as axial vectors), so every interior seam is a mirror plane: a "
                 "sphere that leaned on a side wall now leans on its own image, and the packing keeps its lateral "
                 "confinement. Plain shifted copies (`--tiling shift`) turn the seams into free faces: the settled "
                 "packing leans on its side walls, so each copy relaxes sideways during the run and its contact "
                 "number drifts away from the reference packing's (1.23 vs 1.57 contacts per particle after 3,200 "
                 "steps in a 2 x 2 test, against 1.54 for mirror tiling), which would bias a per-particle cost "
                 "comparison. "
                 if any(st.get("tiling") == "mirror" for st in tiled) else
                 "Shifted copies (`--tiling shift`): the seams are free faces where the side-wall contacts were. ")
              + "".join(f"{st['name']}: {st['particles']:,} particles, {st['seam_contacts']} contacts across "
                        f"the seams at the start. " for st in tiled),
              f"* Python-to-Numba dispatch cost of one pass call (included in the per-pass times, "
              f"absent from `advance()`): "
              f"{(out['states'][0].get('dispatch_overhead_seconds') or 0) * 1e6:.1f} us.",
              ""]
    return "\n".join(lines)


def _main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) == 3 and argv[0] == "worker":
        return _worker_main(argv[1], argv[2])
    print("usage: python -m lab.bench worker JOB.json OUT.json (use `grainlab bench`)",
          file=sys.stderr)
    return 2


if __name__ == "__main__":
    raise SystemExit(_main())
