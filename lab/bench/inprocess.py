"""Before against after in one process: two source trees' step loops, each loaded as a package
of its own, advanced in turn from the same state.

``grainlab bench --against REV --in-process`` starts one fresh process in which this checkout's
``dem_core`` and REV's (a temporary git worktree, see ``lockstep.against``) are imported under
two names of their own, builds the benchmark's scene (``states``: the reference packing,
Mindlin with the ledger) in each, and then advances them in turn, ``steps`` steps at a time,
for ``rounds`` rounds, the order swapped every round. A round's figure is the ratio of the two
wall times, so a slow spell of the machine (another process, the host's steal time) slows both
sides of the ratio alike: on this kind of shared 2-core VM it resolves about 1 % where separate
processes (``lockstep``) resolve about 5 %. What it does not see: two simulations share the
caches, so a change that saves memory traffic can look larger than in a process of its own.

The process runs with ``GRAINLAB_NO_CACHE=1``: Numba's on-disk cache pickles the types of the
package that compiled a kernel, and a cache entry written under a borrowed package name breaks
the next normal import. Both trees compile from scratch (a minute or two).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys

#: the process: argv = tree_a tree_b state_file threads ledger warmup steps rounds
SNIPPET = r"""
import importlib.util, json, statistics, sys, time
import numpy as np
from lab.bench.states import load_state
from lab.bench.config import DENSITY, DT, FRICTION, GRAVITY, LEDGER_MODES, POISSON, RESTITUTION, SHEAR_MODULUS

tree_a, tree_b, state_file, threads, ledger, warmup, steps, rounds = sys.argv[1:9]
threads, warmup, steps, rounds = int(threads), int(warmup), int(steps), int(rounds)


def load(tree, name):
    spec = importlib.util.spec_from_file_location(name, f"{tree}/dem_core/__init__.py",
                                                  submodule_search_locations=[f"{tree}/dem_core"])
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def build(pkg, state):
    led, per_particle = LEDGER_MODES[ledger]
    sphere = pkg.Material.from_shear_modulus("chrome_steel", DENSITY, SHEAR_MODULUS, POISSON)
    wall = pkg.Material.from_shear_modulus("steel_wall", DENSITY, SHEAR_MODULUS, POISSON)
    return pkg.Simulation(position=state["position"], radius=state["radius"], velocity=state["velocity"],
                          spin=state["spin"], particle_material="chrome_steel", materials=[sphere, wall],
                          walls=pkg.box_walls([0.0, 0.0, 0.0], state["box"], "steel_wall"),
                          interactions=[pkg.Interaction(friction=FRICTION, restitution=RESTITUTION)],
                          tangential="mindlin", dt=DT, gravity=GRAVITY, threads=threads, ledger=led,
                          particle_energy=per_particle)


import numba
numba.set_num_threads(threads)
state = load_state(state_file)
sims = [build(load(tree_a, "grainlab_tree_a"), state), build(load(tree_b, "grainlab_tree_b"), state)]
for sim in sims:
    sim.advance(warmup)
wall = [[], []]
order = [0, 1]
for r in range(rounds):
    for k in order:
        t0 = time.perf_counter()
        sims[k].advance(steps)
        wall[k].append(time.perf_counter() - t0)
    order.reverse()
n = int(state["position"].shape[0])
same = all(np.array_equal(getattr(sims[0].P, key), getattr(sims[1].P, key))
           for key in ("position", "velocity", "spin"))
print(json.dumps({"particles": n, "wall": wall, "threads_ran": [s.threads for s in sims],
                  "same_state": bool(same), "steps_done": [int(s.step) for s in sims]}))
"""


def in_process(tree_a, tree_b, state_file, threads=1, ledger="on", warmup=200, steps=300,
               rounds=30, repo=None) -> dict:
    """Trees ``tree_a`` (before) and ``tree_b`` (after) in one fresh process (module docstring).

    Returns {particles, wall (seconds per call, one list per tree), rate_a, rate_b (median
    particle-steps/s), speedups (b over a, per round), speedup (their median), quartiles,
    same_state (whether both ended bit for bit in the same state)}.
    """
    repo = os.path.abspath(repo or tree_b)
    env = dict(os.environ, PYTHONPATH=repo, NUMBA_NUM_THREADS=str(threads), GRAINLAB_NO_CACHE="1")
    env.pop("NUMBA_CACHE_DIR", None)
    out = subprocess.run([sys.executable, "-c", SNIPPET, os.path.abspath(tree_a), os.path.abspath(tree_b),
                          os.path.abspath(state_file), str(threads), ledger, str(warmup), str(steps),
                          str(rounds)], cwd=repo, env=env, capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"the in-process benchmark failed:\n{out.stderr[-2000:]}")
    res = json.loads(out.stdout.strip().splitlines()[-1])
    import numpy as np

    wa, wb = (np.asarray(w) for w in res["wall"])
    ratios = wa / wb
    n = res["particles"]
    res.update(rate_a=float(n * steps / np.median(wa)), rate_b=float(n * steps / np.median(wb)),
               speedups=[float(x) for x in ratios], speedup=float(np.median(ratios)),
               quartiles=[float(np.percentile(ratios, 25)), float(np.percentile(ratios, 75))])
    return res


def render(res) -> str:
    """The in-process result as a short table."""
    s = res["settings"]
    lines = [f"in one process on {res.get('state', '?')} ({res['particles']} particles), {s['rounds']} rounds of "
             f"{s['steps']} steps after {s['warmup']} warm-up steps, {s['threads']} thread(s), ledger {s['ledger']}"
             + (f"; this tree is {res['this_revision']}" if res.get("this_revision") else ""),
             "| tree | median [M particle-steps/s] |", "|---|---|",
             f"| {res['revision']} | {res['rate_a'] / 1e6:.3f} |",
             f"| this tree | {res['rate_b'] / 1e6:.3f} |",
             "",
             f"this tree / {res['revision']}, per round: median {res['speedup']:.3f}, quartiles "
             f"{res['quartiles'][0]:.3f} and {res['quartiles'][1]:.3f}; the two ended in the same state bit for "
             f"bit: {'yes' if res['same_state'] else 'no'}"]
    return "\n".join(lines)
