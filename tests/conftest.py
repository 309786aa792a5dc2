"""Shared test setup. The tests are filed by kind: ``unit/`` (kernels, registries, the layout and
the term table), ``physics/`` (closed-form answers, conservation laws, the ledger's closure),
``properties/`` (structural properties of the contact pass and a plain reference of it) and
``integration/`` (the command line, the shear box, sweeps, reports, interruptions, the
benchmark). Their helpers live here in ``tests/``: ``tolerances`` (every tolerance, once),
``naive`` and ``reference_pass`` (independent references), ``synthetic_runs``,
``interrupt_trials`` and ``paths``.

Under ``make test`` (pytest-xdist, ``--dist loadfile``) the files are handed to the workers by
``_Lanes`` below: heaviest first, each on the worker of its lane."""
import os
import sys

import pytest

# the helpers above, importable from every test folder
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

os.environ.setdefault("NUMBA_NUM_THREADS", "2")

#: file -> (lane, seconds): the CPU seconds each file takes alone in one process (its subprocesses
#: included, measured on the 2-core VM), and its lane. Compiling the step loop of one contact model
#: costs about 20 s in each process that runs it, so files that compile the same models share a
#: lane (chosen from a trace of the models each file compiles): lane 0 the physics and property
#: files and the shear box, lane 1 the files that work in other processes (sweeps, interruptions,
#: the benchmark's tree), the reports and the CUDA path. A file not listed counts as the heaviest
#: of either lane (a new file starts early, where it cannot stretch the end of the run). Only the
#: order and the worker change with these numbers; every file still runs whole on one worker.
FILES = {
    "tests/physics/test_solver.py": (0, 275),
    "tests/physics/test_never_silently_wrong.py": (0, 190),
    "tests/integration/test_shear_box.py": (0, 120),
    "tests/physics/test_verification.py": (0, 120),
    "tests/physics/test_wall_split.py": (0, 100),
    "tests/properties/test_reference_pass.py": (0, 100),
    "tests/properties/test_pass_properties.py": (0, 95),
    "tests/physics/test_hard_cases.py": (0, 80),
    "tests/physics/test_fused_kicks.py": (0, 165),
    "tests/physics/test_coulomb_paper.py": (0, 60),
    "tests/unit/test_time_step.py": (0, 27),
    "tests/physics/test_energy.py": (0, 26),
    "tests/unit/test_kernels.py": (0, 11),
    "tests/properties/test_properties.py": (0, 10),
    "tests/unit/test_layout.py": (0, 8),
    "tests/integration/test_threads.py": (0, 5),
    "tests/unit/test_courant_claims.py": (0, 5),
    "tests/integration/test_cli.py": (0, 4),
    "tests/integration/test_sweep.py": (1, 250),
    "tests/integration/test_postprocess.py": (1, 122),
    "tests/cuda/test_cuda_path.py": (1, 122),
    "tests/integration/test_interruptions.py": (1, 105),
    "tests/integration/test_shear_resume.py": (1, 150),
    "tests/integration/test_bad_input.py": (1, 76),
    "tests/integration/test_bench.py": (1, 66),
    "tests/unit/test_contact_registry.py": (1, 43),
    "tests/integration/test_peer.py": (1, 25),
    "tests/unit/test_term_table.py": (1, 23),
    "tests/unit/test_shear_box_scene.py": (1, 10),
    "tests/unit/test_frame_schedule.py": (1, 3),
}
LANES = 2


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_make_scheduler(config, log):
    """``--dist loadfile`` on two lanes (``FILES``); any other mode is xdist's own."""
    if config.getvalue("dist") != "loadfile":
        return None
    try:
        from xdist.scheduler import LoadFileScheduling
    except ImportError:
        return None

    class _Lanes(LoadFileScheduling):
        """xdist's file scheduling, but a worker asking for a file gets the heaviest one left of
        its lane (gw0, gw2, ... lane 0; gw1, gw3, ... lane 1), or of no lane, and once those are
        done the lightest one left of the other lane. xdist's own order, by the number of tests
        in a file, put the heaviest files, which have few tests, last."""

        def _assign_work_unit(self, node):
            digits = "".join(c for c in node.gateway.id if c.isdigit())
            lane = int(digits or 0) % LANES
            mine = [s for s in self.workqueue if FILES.get(s, (lane, 0))[0] == lane]
            if mine:
                scope = max(mine, key=lambda s: FILES.get(s, (lane, float("inf")))[1])
            else:
                scope = min(self.workqueue, key=lambda s: FILES[s][1])
            self.workqueue.move_to_end(scope, last=False)
            super()._assign_work_unit(node)

    return _Lanes(config, log)
