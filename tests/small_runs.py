"""Small real runs and scene overrides that several test files share (each file still runs its
own copy: pytest-xdist keeps a file on one worker, not a session)."""
import numpy as np

from paths import SCENES

DEMO = str(SCENES / "demo.toml")
# 400 spheres, 7.5 diameters across: about the smallest box that shears quasi-statically (in a
# 250-sphere box single rearrangements unbalance the two halves by several % of the peak force)
SMALL = ["sample.count=400", "shear_box.length=0.015", "shear_box.width=0.015",
         "protocol.target_displacement=0.0006", "protocol.shear_samples=200",
         "protocol.max_inertial_number=5e-4",
         "simulation.threads=1", "simulation.courant=0.25", "protocol.frames=3"]


# the sweep tests' tiny shear scene (150 spheres)
TINY = ["sample.count=150", "shear_box.length=0.011", "shear_box.width=0.011",
        "protocol.target_displacement=0.0003", "protocol.shear_samples=50", "protocol.frames=2",
        "simulation.threads=1", "simulation.courant=0.3", "sample.preparation_friction=0.3"]


def short_pour(tmp_path_factory):
    """One real (non-shear) run per test session, shared by test_energy and test_postprocess."""
    path = tmp_path_factory.getbasetemp() / "analysis_pour.nc"
    if not path.exists():
        from dem_core import Scene, run

        scene = Scene.from_toml(str(SCENES / "pour.toml"),
                                overrides=["simulation.duration=0.03", "particles.generate.count=300",
                                           "output.frames=5", "output.samples=200"])
        run(scene, str(path), progress=False, log=lambda *a: None)
    return path




def jittered_lattice(rng, radius=1e-3):
    """27 spheres on a 3 x 3 x 3 cubic lattice of spacing 1.975 R, jittered by up to 0.002 R,
    radii 0.99 to 1.0 R (overlaps of up to about 2.5 % of R between neighbours): (positions,
    radii) drawn from ``rng``."""
    grid = np.array([(a, b, c) for a in range(3) for b in range(3) for c in range(3)], dtype=float)
    pos = grid * 1.975 * radius + rng.uniform(-0.002, 0.002, grid.shape) * radius
    return pos, radius * rng.uniform(0.99, 1.0, grid.shape[0])
