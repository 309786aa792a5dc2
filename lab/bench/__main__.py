"""``python -m lab.bench worker JOB.json OUT.json``: one benchmark worker process, started by
``grainlab bench`` (``workers._main``)."""
from .workers import _main

if __name__ == "__main__":
    raise SystemExit(_main())
