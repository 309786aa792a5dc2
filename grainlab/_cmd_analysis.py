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
    return " ".join(shlex.quote(p) for p in parts)


def _missing(paths):
    bad = [p for p in paths if not os.path.isfile(p)]
    for p in bad:
        print(f"grainlab: no such dataset: {p}", file=sys.stderr)
    return bad


def _sweep_folder(args):
    """The sweep folder named by ``args.runs`` (one directory holding ``sweep.json``), else None."""
    if len(args.runs) != 1 or not os.path.isdir(args.runs[0]):
        return None
    from dem_core.sweep import MANIFEST

    if not os.path.isfile(os.path.join(args.runs[0], MANIFEST)):
        return None
    return args.runs[0]


def cmd_report(args):
    dirs = [p for p in args.runs if os.path.isdir(p)]
    if dirs:
        folder = _sweep_folder(args)
        if folder is None:
            print("grainlab report: a folder must be one sweep folder (holding sweep.json, written by "
                  f"grainlab sweep), given alone: {', '.join(dirs)}", file=sys.stderr)
            return 2
        from postprocess.sweep_report import make_sweep_report

        try:
            path = make_sweep_report(folder, args.output, command=_command_line(args), tolerance=args.tolerance,
                                     dpi=args.dpi)
        except ValueError as exc:
            print(f"grainlab report: {exc}", file=sys.stderr)
            return 2
        print(f"report: {path}")
        return 0
    if _missing(args.runs):
        return 2
    from postprocess.report import make_report

    path = make_report(args.runs, args.output, command=_command_line(args), frame=args.frame,
                       tolerance=args.tolerance, dpi=args.dpi, chunks=None if args.eager else "lazy")
    print(f"report: {path}")
    return 0


def cmd_vtk(args):
    if _missing([args.run]):
        return 2
    from postprocess.vtk import export_vtk

    frames = None
    if args.frames:
        frames = [int(f) for f in args.frames.split(",") if f.strip()]
    out = export_vtk(args.run, args.output, frames=frames, encoding="ascii" if args.ascii else "raw")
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
    p.set_defaults(func=cmd_report)

    p = sub.add_parser("vtk", help="ParaView files (.vtp per frame + .pvd time series) of a run")
    p.add_argument("run", metavar="RUN.nc", help="dataset written by grainlab run")
    p.add_argument("-o", "--output", default="vtk", help="output folder (default vtk/)")
    p.add_argument("--frames", default="", help="comma-separated frame indices (default all; negative from the end)")
    p.add_argument("--ascii", action="store_true", help="readable ASCII arrays instead of raw binary")
    p.set_defaults(func=cmd_vtk)
