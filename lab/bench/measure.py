"""One state with all its configurations, measured in one process (``measure_state``): build,
warm-up, the timed ``advance()`` rounds in lockstep (``_throughput``), the time split, the
rebuild and output timings, and the summary of each configuration (throughput, contact counts,
the memory of its arrays ``solver_bytes``)."""
from __future__ import annotations

import sys
import time

import numpy as np

from .config import Protocol
from .passes import PASSES, _time_passes, measure_output
from .quiet import MachineBusy, _QuietGate, _loadavg, _machine_busy, _usage, other_load
from .states import _set_threads, build_simulation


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
