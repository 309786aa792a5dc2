"""The figures derived from a benchmark's measurements: the acceptance figures and the scaling
tables (``summarize``), and the per-step time split of one configuration (``_split_table``)."""
from __future__ import annotations

from .config import ACCEPTANCE_STATE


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
    # the fused kick (a run of git 9b24ade or later); the split kicks in an older benchmark file
    integration = p["fused_kick"] if "fused_kick" in p else p["opening_kick_drift"] + p["closing_kick"]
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
