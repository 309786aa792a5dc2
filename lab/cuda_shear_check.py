"""A shear box sheared on the CUDA path against the CPU path, from one prepared sample.

The sweep tests' 150-sphere box is prepared and consolidated on the CPU, then sheared by 20 um
(servo cap, moving upper half, the ten walls' forces of Formula 5) once on each device from
that checkpoint; prints the largest difference of the sampled shear and normal stress,
vertical strain, closure residual and contact count. On Numba's CUDA simulator (set here when
no GPU is used) the shear takes about three minutes.

    python -m lab.cuda_shear_check
"""
from __future__ import annotations

import os
import sys
import tempfile
import time
import warnings


def main() -> int:
    os.environ.setdefault("NUMBA_ENABLE_CUDASIM", "1")
    warnings.simplefilter("ignore")
    import numpy as np

    from dem_core.output import open_run
    from dem_core.protocols.shear_run import run_shear_test
    from dem_core.scene import Scene
    from dem_core.scenes import scene_path

    tiny = ["sample.count=150", "shear_box.length=0.011", "shear_box.width=0.011", "simulation.threads=1",
            "simulation.courant=0.3", "sample.preparation_friction=0.3"]
    prepare = tiny + ["protocol.target_displacement=0.0003", "protocol.shear_samples=50", "protocol.frames=2"]
    short = tiny + ["protocol.target_displacement=0.00002", "protocol.shear_samples=10", "protocol.frames=1"]
    quiet = dict(progress=False, log=lambda *a: None)
    with tempfile.TemporaryDirectory() as tmp:
        prep = os.path.join(tmp, "prepared.nc")
        run_shear_test(Scene.from_toml(scene_path("demo"), overrides=prepare), prep, **quiet)
        runs = {}
        for device in ("cpu", "cuda"):
            os.environ["GRAINLAB_DEVICE"] = device
            out = os.path.join(tmp, f"shear_{device}.nc")
            t0 = time.perf_counter()
            run_shear_test(Scene.from_toml(scene_path("demo"), overrides=short), out, from_checkpoint=prep, **quiet)
            print(f"{device}: sheared in {time.perf_counter() - t0:.1f} s")
            runs[device] = open_run(out).load()
        a, b = runs["cpu"], runs["cuda"]
        print(f"devices in the datasets: {a.attrs.get('device')}, {b.attrs.get('device')}")
        for name in ("shear_stress", "normal_stress", "vertical_strain", "closure_residual_relative", "contacts"):
            x, y = np.asarray(a[name], float), np.asarray(b[name], float)
            scale = max(float(np.nanmax(np.abs(x))), 1e-300)
            print(f"  {name:28s} largest difference / largest value: {float(np.nanmax(np.abs(x - y))) / scale:.2e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
