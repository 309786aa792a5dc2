"""The benchmark's reference scene and what it asks of a run: the paper's chrome-steel spheres
and their contact law (named constants), the reference packings and the acceptance targets, the
output cadence of the "output" share, the ledger modes, and the protocol (``Protocol``) and
configuration (``Config``) of one timed simulation."""
from __future__ import annotations

from dataclasses import dataclass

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
