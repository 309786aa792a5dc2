"""``grainlab sweep``: parameter studies of shear-box scenes on Dask (see ``lab.sweep``).

Imported by ``grainlab.cli`` for every command, so nothing heavy (dask, numba) is imported at
load time.
"""
from __future__ import annotations

import shlex
import sys


def _command_line(args) -> str:
    parts = ["grainlab", "sweep", args.scene]
    if args.reduced:
        parts.append("--reduced")
    for v in args.vary:
        parts += ["--vary", v]
    if args.zip:
        parts.append("--zip")
    parts += ["-o", args.output]
    for s in args.set:
        parts += ["--set", s]
    if args.scheduler:
        parts += ["--scheduler", args.scheduler]
    if args.workers:
        parts += ["--workers", str(args.workers)]
    if args.threads_per_case != 1:
        parts += ["--threads-per-case", str(args.threads_per_case)]
    for flag in ("force", "force_prepare"):
        if getattr(args, flag):
            parts.append("--" + flag.replace("_", "-"))
    return " ".join(shlex.quote(p) for p in parts)


def cmd_sweep(args):
    from dem_core.checks import output_folder
    from dem_core.errors import SceneError
    from lab.sweep import PRESETS, plan_sweep, preset
    from grainlab._args import positive_int

    positive_int("--workers", args.workers)
    positive_int("--threads-per-case", args.threads_per_case, allow_none=False)
    if not args.interval > 0:
        from dem_core.errors import UsageError

        raise UsageError(f"--interval {args.interval}: must be a positive number of seconds")

    try:
        if args.scene in PRESETS:
            p = preset(args.scene, reduced=args.reduced)
            keys = [v.split("=", 1)[0].strip() for v in args.vary]
            vary = [f"{k}={','.join(v)}" for k, v in p["vary"] if k not in keys] + list(args.vary)
            scene, zip_, preset_name = p["scene"], p["zip"] or args.zip, args.scene
            overrides = p["overrides"] + list(args.set)
        else:
            if args.reduced:
                print(f"grainlab sweep: --reduced belongs to the sweep presets ({', '.join(sorted(PRESETS))}); "
                      "give a scene's reduced size with --set", file=sys.stderr)
                return 2
            if not args.vary:
                print("grainlab sweep: give at least one --vary key=v1,v2,... (or a sweep preset: "
                      f"{', '.join(sorted(PRESETS))})", file=sys.stderr)
                return 2
            scene, vary, zip_, overrides, preset_name = args.scene, list(args.vary), args.zip, list(args.set), None
        plan = plan_sweep(scene, vary, zip=zip_, overrides=overrides, force_prepare=args.force_prepare,
                          preset_name=preset_name, reduced=args.reduced)
    except SceneError as exc:
        print(f"grainlab sweep: {exc}", file=sys.stderr)
        return 2
    bad = plan.validate()
    if args.dry_run:
        print(plan.describe())
        if bad:
            for name, msg in bad:
                print(f"grainlab sweep: case {name}: invalid scene: {msg}", file=sys.stderr)
            return 2
        return 0
    if bad:
        name, msg = bad[0]
        raise SceneError(f"case {name} ({len(bad)} of {len(plan.cases)} case(s) invalid): {msg}")
    output_folder(args.output, "the sweep")
    try:
        import distributed  # noqa: F401
    except ImportError:
        print("grainlab sweep needs dask.distributed: pip install 'grainlab[dask]'", file=sys.stderr)
        return 2
    from lab.sweep import run_sweep

    if not args.quiet:
        print(plan.describe(), file=sys.stderr)
    try:
        man = run_sweep(plan, args.output, scheduler=args.scheduler, workers=args.workers,
                        threads_per_case=args.threads_per_case, force=args.force,
                        progress=not args.quiet, interval=args.interval, command=_command_line(args))
    except KeyboardInterrupt:
        print(f"\ngrainlab sweep: interrupted; rerun the same command to resume ({args.output}/sweep.json)",
              file=sys.stderr)
        return 130
    failed = [c for c in man["cases"] if c["status"] != "complete"]
    print(f"sweep: {len(man['cases']) - len(failed)} of {len(man['cases'])} case(s) complete in {args.output} "
          f"(report: grainlab report {shlex.quote(args.output)} -o REPORT_DIR)")
    return 1 if failed else 0


def register(sub):
    p = sub.add_parser("sweep", help="parameter study: one shear-box run per combination of values, on Dask",
                       description="Run a shear-box scene for every combination (or, with --zip, every "
                                   "tuple) of the varied values, one NetCDF file per case in DIR, as Dask "
                                   "tasks. Cases that share a prepared sample (same preparation key) "
                                   "prepare it once. Rerunning resumes: complete cases are skipped.")
    p.add_argument("scene", help="scene TOML file, scene preset (demo, mono-paper, poly-paper), or sweep "
                                 "preset (poly-friction, model-courant)")
    p.add_argument("--vary", action="append", default=[], metavar="KEY=V1,V2,...",
                   help="a varied setting and its values (repeatable; e.g. --vary interactions.0.friction=0.1,0.5)")
    p.add_argument("--zip", action="store_true", help="pair the i-th values of every --vary instead of the product")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="sweep folder (files, logs, sweep.json)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scene value in every case (repeatable)")
    p.add_argument("--reduced", action="store_true",
                   help="sweep presets: the reduced size (fewer spheres, proportionally smaller box)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="an existing Dask scheduler (tcp://HOST:PORT); default: a LocalCluster on this machine")
    p.add_argument("--workers", type=int, default=None,
                   help="worker processes of the LocalCluster (default: cores / threads-per-case)")
    p.add_argument("--threads-per-case", type=int, default=1, help="Numba threads of each case (default 1)")
    p.add_argument("--force", action="store_true", help="redo every case, complete or not")
    p.add_argument("--force-prepare", action="store_true",
                   help="every case prepares its own sample (no seeding from a shared checkpoint)")
    p.add_argument("--dry-run", action="store_true", help="print the cases and their preparation groups; run nothing")
    p.add_argument("--interval", type=float, default=30.0, help="seconds between progress lines (default 30)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=cmd_sweep)
