"""Shared test setup. The tests are filed by kind: ``unit/`` (kernels, registries, the layout and
the term table), ``physics/`` (closed-form answers, conservation laws, the ledger's closure),
``properties/`` (structural properties of the contact pass and a plain reference of it) and
``integration/`` (the command line, the shear box, sweeps, reports, interruptions, the
benchmark). Their helpers live here in ``tests/``: ``tolerances`` (every tolerance, once),
``naive`` and ``reference_pass`` (independent references), ``synthetic_runs``,
``interrupt_trials`` and ``paths``."""
import os
import sys

# the helpers above, importable from every test folder
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

os.environ.setdefault("NUMBA_NUM_THREADS", "2")
