"""The benchmark's README (``render_markdown``) from a result of ``run_benchmark``: machine,
acceptance, throughput, the time split of one step, scaling, memory, compile time and method."""
from __future__ import annotations

import os

from .config import (ACCEPTANCE, ACCEPTANCE_STATE, DENSITY, DT, FRICTION, LIGGGHTS, POISSON,
                     RADIUS, RESTITUTION, SHEAR_MODULUS)
from .summary import _split_table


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
              "ledger off (same state, same threads); integration = the fused kick "
              "(the closing half kick of a step and the opening half kick and drift of the next, "
              "one pass on every step of an `advance` call but its last; older runs: opening "
              "kick-drift + closing kick); chunk reduction = `reduce_overlaps` (2 threads: the partial reduction of the steps a fused kick closes); other = step - contact pass - "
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
