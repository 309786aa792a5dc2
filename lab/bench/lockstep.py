"""Before against after: the step loop of two source trees timed alternately in one run.

``grainlab bench --against REV`` checks out ``REV`` into a temporary git worktree and times the
benchmark's scene (``states.build_simulation``: the reference packing, Mindlin with the
ledger) in it and in this checkout, one after the other, round after round, in fresh
processes, so that both see the same machine load; it prints each tree's median
particle-steps per second over the rounds and their ratio. A figure measured on another day
is context, not a ratio: this is the ratio.

Each process builds the scene with the tree's own ``lab.bench.load_state`` and
``build_simulation`` (present under these names in every tree since the laboratory wing), runs
``warmup`` steps (compilation included) and then times ``repeats`` runs of ``steps`` steps; the
round's figure is their median.
"""
from __future__ import annotations

import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile

#: what one process runs, in the tree it is started in (its own lab.bench)
SNIPPET = r"""
import json, sys, time
from lab.bench import build_simulation, load_state
state_file, threads, ledger, warmup, steps, repeats = sys.argv[1:7]
sim = build_simulation(load_state(state_file), threads=int(threads), ledger=ledger)
sim.advance(int(warmup))
rates = []
for _ in range(int(repeats)):
    t0 = time.perf_counter()
    sim.advance(int(steps))
    rates.append(sim.P.position.shape[0] * int(steps) / (time.perf_counter() - t0))
rates.sort()
print(json.dumps({"particles": int(sim.P.position.shape[0]), "rate": rates[len(rates) // 2]}))
"""


def time_tree(tree, state_file, threads=1, ledger="on", warmup=200, steps=300, repeats=3) -> dict:
    """One process of ``tree``: {particles, rate} (median particle-steps/s of its timed runs)."""
    env = dict(os.environ, PYTHONPATH=os.path.abspath(tree), NUMBA_NUM_THREADS=str(threads))
    out = subprocess.run([sys.executable, "-c", SNIPPET, os.path.abspath(state_file), str(threads), ledger,
                          str(warmup), str(steps), str(repeats)],
                         cwd=tree, env=env, capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"the benchmark process in {tree} failed:\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def lockstep(trees: dict, state_file, rounds=5, log=print, **kw) -> dict:
    """Time every tree of ``trees`` ({label: folder}) once per round, alternating which goes
    first; returns {label: {rates, median}} and, for two trees, ``ratio`` = second / first."""
    labels = list(trees)
    result = {label: {"rates": []} for label in labels}
    for r in range(rounds):
        order = labels if r % 2 == 0 else labels[::-1]
        for label in order:
            got = time_tree(trees[label], state_file, **kw)
            result[label]["rates"].append(got["rate"])
            result[label]["particles"] = got["particles"]
            log(f"round {r + 1}/{rounds}: {label:>8s} {got['rate'] / 1e6:7.3f} M particle-steps/s")
    for label in labels:
        result[label]["median"] = statistics.median(result[label]["rates"])
    if len(labels) == 2:
        result["ratio"] = result[labels[1]]["median"] / result[labels[0]]["median"]
    return result


def against(revision, repo, state_file, rounds=5, log=print, in_process=False, **kw) -> dict:
    """Lockstep of git ``revision`` (a temporary worktree, removed afterwards) against ``repo``
    as it is checked out now (uncommitted edits included); ``in_process``: both in one process
    instead (``inprocess.in_process``, which takes no ``repeats``)."""
    work = tempfile.mkdtemp(prefix="grainlab-against-")
    tree = os.path.join(work, "tree")
    subprocess.run(["git", "-C", repo, "worktree", "add", "--detach", tree, revision], check=True,
                   capture_output=True, text=True)
    try:
        if in_process:
            from .inprocess import in_process as run_in_process

            log(f"{revision} and this tree in one process, {rounds} rounds (both compile first: a minute or two)")
            kw.pop("repeats", None)
            res = run_in_process(tree, repo, state_file, rounds=rounds, repo=repo, **kw)
            res["method"] = "in-process"
        else:
            res = lockstep({revision: tree, "this tree": repo}, state_file, rounds=rounds, log=log, **kw)
    finally:
        subprocess.run(["git", "-C", repo, "worktree", "remove", "--force", tree], capture_output=True)
        shutil.rmtree(work, ignore_errors=True)
    res["revision"] = revision
    head = subprocess.run(["git", "-C", repo, "describe", "--always", "--dirty"], capture_output=True, text=True)
    res["this_revision"] = head.stdout.strip() or "unknown"
    res["state"] = os.path.basename(state_file)
    res["settings"] = dict(kw, rounds=rounds)
    return res


def render(res) -> str:
    """The lockstep result as a short table."""
    labels = [k for k in res if isinstance(res[k], dict) and "median" in res[k]]
    lines = [f"lockstep on {res.get('state', '?')} ({res[labels[0]].get('particles', '?')} particles), "
             f"{res['settings'].get('rounds')} rounds, settings {json.dumps(res['settings'])}"
             + (f"; this tree is {res['this_revision']}" if res.get("this_revision") else ""),
             "| tree | median [M particle-steps/s] | rounds |", "|---|---|---|"]
    for label in labels:
        rates = ", ".join(f"{r / 1e6:.3f}" for r in res[label]["rates"])
        lines.append(f"| {label} | {res[label]['median'] / 1e6:.3f} | {rates} |")
    if "ratio" in res:
        lines.append(f"\nthis tree / {res.get('revision', labels[0])}: {res['ratio']:.3f}")
    return "\n".join(lines)
