"""``grainlab`` command line: run, verify, report, bench, sweep, vtk."""
from __future__ import annotations

import argparse
import os
import sys


def _preset_path(name):
    """A scene file, or the file of a preset shipped with the package; None if neither."""
    from dem_core.errors import SceneError
    from dem_core.sweep import scene_path

    try:
        return scene_path(name)
    except SceneError:
        return None


def cmd_run(args):
    from grainlab._cmd_shear import run_for_cli

    path = _preset_path(args.scene)
    if path is None:
        print(f"grainlab run: no scene file or preset named {args.scene!r}", file=sys.stderr)
        return 2
    rc, _ = run_for_cli("grainlab run", path, args.output, overrides=args.set, threads=args.threads,
                        progress=not args.quiet, from_checkpoint=args.from_checkpoint)
    return rc


def cmd_verify(args):
    from dem_core.verification import closure_convergence, run_verification

    if args.closure:
        closure_convergence(args.closure, overrides=args.set, out=sys.stdout)
        return 0
    ok = run_verification(courant=args.courant, quick=args.quick, out=sys.stdout)
    return 0 if ok else 1


def main(argv=None):
    parser = argparse.ArgumentParser(prog="grainlab", description="A virtual laboratory for granular materials (DEM).")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("run", help="run a scene (TOML file or preset name) and write a NetCDF dataset")
    p.add_argument("scene", help="scene TOML file, or a preset name (pour, demo, mono-paper, poly-paper)")
    p.add_argument("-o", "--output", default="run.nc", help="output NetCDF file (default run.nc)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scene value, e.g. --set simulation.courant=0.1 (repeatable)")
    p.add_argument("--threads", type=int, default=None, help="threads (default: the scene's)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.add_argument("--from", dest="from_checkpoint", default=None, metavar="DATASET",
                   help="shear-box scenes: start shearing from the sample prepared in DATASET")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("verify", help="run the particle-level benchmark suite (Chung & Ooi 2011) and print a table")
    p.add_argument("--courant", type=float, default=None, help="Courant number (default: the suite's)")
    p.add_argument("--quick", action="store_true", help="fewer impact angles and speeds")
    p.add_argument("--closure", nargs="?", const="pour", default=None, metavar="SCENE",
                   help="instead: the energy-closure residual of SCENE (default pour) at C = 0.1, 0.05, 0.025 and its order")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="scene overrides for --closure")
    p.set_defaults(func=cmd_verify)

    # command groups living in their own modules: each has register(subparsers)
    import importlib

    for name in ("grainlab._cmd_shear", "grainlab._cmd_analysis", "grainlab._cmd_bench", "grainlab._cmd_sweep"):
        try:
            mod = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name != name:
                raise
            continue
        mod.register(sub)

    args = parser.parse_args(argv)
    _show_warnings_plainly()
    return args.func(args)


def _show_warnings_plainly():
    """A ``GrainlabWarning`` prints as one 'warning: ...' line above any progress bar (the run
    already gives each warning once; it also goes into the dataset's ``warnings``)."""
    import warnings

    from dem_core.errors import GrainlabWarning

    default = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, GrainlabWarning):
            from tqdm import tqdm

            tqdm.write(f"warning: {message}", file=sys.stderr)
        else:
            default(message, category, filename, lineno, file, line)

    warnings.showwarning = show
    warnings.simplefilter("always", GrainlabWarning)


if __name__ == "__main__":
    raise SystemExit(main())
