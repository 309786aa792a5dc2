"""``grainlab report`` and ``grainlab vtk``: the analysis side of the command line.

Imported by ``grainlab.cli`` for every command, so this module imports nothing heavy at load
time; the analysis packages are imported when a command runs.
"""
from __future__ import annotations

import os
import shlex
import sys


def _command_line(args) -> str:
    """The canonical command line that reproduces ``args`` (the report's header)."""
    parts = ["grainlab", "report", *args.runs, "-o", args.output]
    if args.frame != -1:
        parts += ["--frame", str(args.frame)]
    if args.tolerance != 1e-3:
        parts += ["--tolerance", repr(args.tolerance)]
    if args.dpi != 110:
        parts += ["--dpi", str(args.dpi)]
    if args.eager:
        parts.append("--eager")
    for c in getattr(args, "compare", []):
        parts += ["--compare", c]
    return " ".join(shlex.quote(p) for p in parts)


def _datasets(paths):
    """Every path checked as a grainlab dataset (``DatasetError`` names the first bad one)."""
    from dem_core.output import dataset_file

    return [dataset_file(p) for p in paths]


def _frame_count(path) -> int:
    import netCDF4

    with netCDF4.Dataset(path) as nc:
        return len(nc.dimensions["frame"]) if "frame" in nc.dimensions else 0


def _check_frame(option, value, n):
    from dem_core.errors import UsageError

    if n == 0:
        return
    if not -n <= value < n:
        raise UsageError(f"{option} {value}: the dataset has {n} frame(s): 0..{n - 1}, or -{n}..-1 from the end")


def _sweep_folder(args):
    """The sweep folder named by ``args.runs`` (one directory holding ``sweep.json``), else None."""
    if len(args.runs) != 1 or not os.path.isdir(args.runs[0]):
        return None
    from lab.sweep import MANIFEST

    if not os.path.isfile(os.path.join(args.runs[0], MANIFEST)):
        return None
    return args.runs[0]


def cmd_report(args):
    from dem_core.checks import output_folder
    from dem_core.errors import UsageError

    if args.dpi <= 0 or args.dpi > 2000:
        raise UsageError(f"--dpi {args.dpi}: must lie in 1..2000 (dots per inch of the figures)")
    if not (args.tolerance > 0):
        raise UsageError(f"--tolerance {args.tolerance}: must be a positive fraction")
    dirs = [p for p in args.runs if os.path.isdir(p) and not p.endswith(".nc")]
    if dirs:
        if args.compare:
            raise UsageError("--compare draws measured curves against run datasets (RUN.nc), not a sweep folder")
        folder = _sweep_folder(args)
        if folder is None:
            print("grainlab report: a folder must be one sweep folder (holding sweep.json, written by "
                  f"grainlab sweep), given alone: {', '.join(dirs)}", file=sys.stderr)
            return 2
        from postprocess.sweep_report import make_sweep_report

        output_folder(args.output)
        try:
            path = make_sweep_report(folder, args.output, command=_command_line(args), tolerance=args.tolerance,
                                     dpi=args.dpi)
        except ValueError as exc:
            print(f"grainlab report: {exc}", file=sys.stderr)
            return 2
        print(f"report: {path}")
        return 0
    files = _datasets(args.runs)
    for f in files:
        if os.path.realpath(f) == os.path.realpath(args.output):
            raise UsageError(f"-o {args.output}: that is a dataset to report on")
    output_folder(args.output)
    if args.frame != -1:
        for f in files:
            _check_frame("--frame", args.frame, _frame_count(f))
    from postprocess.report import make_report

    from postprocess.compare import read_measured

    try:
        measured = [read_measured(c) for c in args.compare]
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    path = make_report(files, args.output, command=_command_line(args), frame=args.frame,
                       tolerance=args.tolerance, dpi=args.dpi, chunks=None if args.eager else "lazy",
                       compare=measured)
    print(f"report: {path}")
    return 0


def cmd_vtk(args):
    from dem_core.checks import output_folder
    from dem_core.errors import DatasetError, UsageError

    (path,) = _datasets([args.run])
    n = _frame_count(path)
    if n == 0:
        raise DatasetError(f"{args.run}: the dataset holds no frames (its run stopped before the first "
                           "one was written): there is nothing to export")
    frames = None
    if args.frames:
        try:
            frames = [int(f) for f in args.frames.split(",") if f.strip()]
        except ValueError:
            raise UsageError(f"--frames {args.frames!r}: expected comma-separated frame numbers") from None
        for f in frames:
            _check_frame("--frames", f, n)
    output_folder(args.output, "the VTK files")
    from postprocess.vtk import export_vtk

    out = export_vtk(path, args.output, frames=frames, encoding="ascii" if args.ascii else "raw")
    n = len(out["particles"])
    print(f"{n} frame(s) written to {args.output}; open {out['pvd']} in ParaView "
          "(particles: Glyph > Sphere, Scale Array = diameter, Scale Factor = 1)")
    return 0


def register(sub):
    p = sub.add_parser("report", help="Markdown + PNG report of one or several runs (energy closure, maps, forces)")
    p.add_argument("runs", nargs="+", metavar="RUN.nc",
                   help="dataset(s) written by grainlab run; several are overlaid; or one sweep folder "
                        "(grainlab sweep -o DIR): every case overlaid, with a summary table")
    p.add_argument("-o", "--output", default="report", help="output folder (default report/); the report is README.md")
    p.add_argument("--frame", type=int, default=-1, help="frame of the energy maps of a non-shear run (default last)")
    p.add_argument("--tolerance", type=float, default=1e-3, help="closure tolerance of the verdict (default 1e-3)")
    p.add_argument("--dpi", type=int, default=110, help="resolution of the PNG figures (default 110)")
    p.add_argument("--eager", action="store_true", help="read the files into memory instead of lazily with dask")
    p.add_argument("--compare", action="append", default=[], metavar="FILE.csv",
                   help="a measured shear curve to draw against the runs (paper Fig. 3; repeatable): CSV "
                        "with columns shear_strain_percent, stress_ratio and optionally "
                        "vertical_strain_percent, '#' comments, '# label: NAME' (postprocess/compare.py)")
    p.set_defaults(func=cmd_report)

    p = sub.add_parser("vtk", help="ParaView files (.vtp per frame + .pvd time series) of a run")
    p.add_argument("run", metavar="RUN.nc", help="dataset written by grainlab run")
    p.add_argument("-o", "--output", default="vtk", help="output folder (default vtk/)")
    p.add_argument("--frames", default="", help="comma-separated frame indices (default all; negative from the end)")
    p.add_argument("--ascii", action="store_true", help="readable ASCII arrays instead of raw binary")
    p.set_defaults(func=cmd_vtk)
