"""Compile every CUDA kernel of grainlab for a real GPU architecture, without a GPU.

Numba's CUDA simulator runs the kernels as Python, so it cannot tell whether they compile for a
device (whether every leaf function the kernels call, the CPU path's own, lowers to PTX). This
tool answers that on any machine with the CUDA toolkit's NVVM (``pip install
"numba-cuda[cu12]"``): a child process runs a small scene through the CUDA path on the
simulator and records each kernel launch's argument types; this process then builds the same
kernels for the real target and compiles each to PTX for a compute capability (default 9.0,
an H100), reporting its size and compile time.

    python -m lab.cuda_compile [--cc 9.0]
"""
from __future__ import annotations

import argparse
import os
import pickle
import subprocess
import sys
import tempfile
import time
import types

SCENE = ["particles.generate.count=60", "particles.generate.upper=[0.008,0.008,0.03]",
         "box.upper=[0.008,0.008,0.03]", "simulation.threads=1", "simulation.courant=0.2",
         "simulation.device=cuda"]


def record(path: str) -> None:
    """(Child, simulator on.) Run a small pour with walls, friction and rolling friction through
    the CUDA path, a rebuild included; pickle {(builder, key, kernel): argument types}."""
    import numba
    from numba.cuda.simulator import kernel as simulated

    from dem_core.scene import Scene
    from dem_core.scenes import scene_path

    seen = {}
    launch = simulated.FakeCUDAKernel.__call__

    def recording(self, *args):
        name = self.fn.__name__
        if name not in seen and not getattr(self, "_device", False):
            seen[name] = tuple(numba.typeof(a) for a in args)
        return launch(self, *args)

    simulated.FakeCUDAKernel.__call__ = recording
    sim = Scene.from_toml(scene_path("pour"), overrides=SCENE).build()
    sim.advance(3)
    sim._cuda.rebuild()
    sim.advance(2, record=True)
    with open(path, "wb") as fh:
        pickle.dump({"spec": sim.spec, "walls": sim.W.center.shape[0], "kernels": seen}, fh)


def compile_all(cc=(9, 0), log=print) -> list:
    """Compile every recorded kernel for compute capability ``cc``; returns one row per kernel
    (name, PTX lines, seconds) or raises with the kernel that failed."""
    if os.environ.get("NUMBA_ENABLE_CUDASIM", "0") not in ("", "0"):
        raise RuntimeError("lab.cuda_compile compiles for a real GPU: unset NUMBA_ENABLE_CUDASIM")
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "signatures.pkl")
        env = dict(os.environ, NUMBA_ENABLE_CUDASIM="1")
        subprocess.run([sys.executable, "-c", f"from lab.cuda_compile import record; record({path!r})"],
                       check=True, env=env)
        with open(path, "rb") as fh:
            found = pickle.load(fh)
    import numba.cuda.dispatcher as dispatcher
    from numba import cuda

    from dem_core.cuda.cell_kernels import build_cell_kernels
    from dem_core.cuda.step_kernels import build_step_kernels

    # a device function's compile asks the current device for its architecture; there is none
    dispatcher.get_current_device = lambda: types.SimpleNamespace(compute_capability=cc)
    kernels = dict(build_cell_kernels())
    kernels.update(build_step_kernels(found["spec"], found["walls"]))
    by_name = {k.py_func.__name__: k for k in kernels.values()}
    rows = []
    for name, sig in sorted(found["kernels"].items()):
        t0 = time.perf_counter()
        ptx, _ = cuda.compile_ptx(by_name[name].py_func, sig, cc=cc)
        rows.append((name, ptx.count("\n"), time.perf_counter() - t0))
        log(f"  {name:14s} {rows[-1][1]:7d} PTX lines  {rows[-1][2]:6.1f} s")
    missing = sorted(set(by_name) - set(found["kernels"]))
    if missing:
        log(f"  not launched by the recording run (not compiled): {', '.join(missing)}")
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m lab.cuda_compile", description=__doc__.split("\n\n")[0])
    ap.add_argument("--cc", default="9.0", help="compute capability, e.g. 8.0 (A100), 9.0 (H100)")
    args = ap.parse_args(argv)
    cc = tuple(int(x) for x in args.cc.split("."))
    print(f"grainlab CUDA kernels compiled to PTX for compute capability {args.cc}:")
    rows = compile_all(cc)
    print(f"{len(rows)} kernels, {sum(r[2] for r in rows):.1f} s in all")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
