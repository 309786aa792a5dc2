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
  ledger off, same state, same threads), integration (the fused kick,
  ``integrate.fused_kick``: a step's closing and the next step's opening half), chunk reduction (``chunks.reduce_overlaps``, more than one thread), other (the rest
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
arguments ``stepper.build_stepper`` passes them (``_pass_args``, the one place to keep in step
with the loop).

The package, by what each module holds:

- ``config``: the reference scene's constants, the acceptance targets, ``Protocol``, ``Config``
- ``states``: the reference packings, tiling, settled copies, ``build_simulation``
- ``passes``: the time split of a step (``_time_passes``), dispatch and output costs
- ``quiet``: other processes' load, quiet windows, ``MachineBusy``
- ``measure``: one state with all its configurations (``measure_state``)
- ``machine``: machine, git state and source fingerprint
- ``workers``: the worker processes and the compile probe (``python -m lab.bench worker``)
- ``runner``: ``BenchOptions`` and ``run_benchmark``, which writes ``bench.json`` and ``README.md``
- ``summary``, ``report``: the derived figures (``summarize``) and the README (``render_markdown``)
- ``lockstep``: this checkout against another git revision, timed alternately (``grainlab bench --against REV``)

The names below are re-exported so that ``from lab import bench; bench.NAME`` keeps working;
the modules of the package import one another, never this ``__init__``.
"""
from .config import (ACCEPTANCE, ACCEPTANCE_STATE, DENSITY, DT, FRICTION, GRAVITY, LEDGER_MODES,
                     LIGGGHTS, OUTPUT_CADENCE, POISSON, RADIUS, REFERENCE_FILES, RESTITUTION,
                     SETTLE_STEPS, SHEAR_MODULUS, TILE_SOURCE, Config, Protocol)
from .machine import git_state, machine_info, solver_fingerprint
from .measure import (_contact_counts, _not_measured, _stats, _throughput, measure_state,
                      solver_bytes)
from .passes import (PASSES, _dispatch_overhead, _pass_args, _restore, _snapshot, _time_passes,
                     measure_output)
from .quiet import (MachineBusy, _cpus, _loadavg, _machine_busy, _QuietGate, _usage, other_load,
                    wait_quiet)
from .report import _fmt, _verdict, render_markdown
from .runner import _STATE_KEYS, BenchOptions, run_benchmark
from .states import (TILINGS, _data_rows, _set_threads, build_simulation, load_state,
                     reference_dir, repo_root, seam_overlaps, settle_state, tile_state, tiles_for)
from .summary import _split_table, summarize
from .workers import (_PROBE_SNIPPET, _job_state, _main, _probe_main, _run_worker, _worker_main,
                      compile_probe)
