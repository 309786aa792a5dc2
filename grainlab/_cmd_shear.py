"""``grainlab demo`` and shear-box runs."""
from __future__ import annotations

import os
import sys


def run_scene_file(path, output, overrides=(), threads=None, progress=True, from_checkpoint=None, resume=False):
    """Run a scene file of any kind; shear-box scenes run their whole protocol.

    ``from_checkpoint``: a shear-box dataset whose prepared sample seeds this run.
    ``resume``: carry on the shear run in ``output`` from its last shear checkpoint (any phase).
    """
    from dem_core import Scene, SceneError, run
    from dem_core.protocols.shear_run import run_shear_test

    scene = Scene.from_toml(path, overrides=overrides)
    if scene.kind == "shear_box":
        return run_shear_test(scene, output, progress=progress, threads=threads,
                              from_checkpoint=from_checkpoint, resume=resume)
    if from_checkpoint is not None or resume:
        raise SceneError(f"{'--from' if from_checkpoint is not None else '--resume'} works with shear-box scenes only")
    return run(scene, output, progress=progress, threads=threads)


def run_for_cli(prog, path, output, overrides=(), threads=None, progress=True, from_checkpoint=None, resume=False):
    """``run_scene_file`` for a command: returns (exit status, summary), errors printed.

    2: invalid scene; 3: the run stopped (watchdog, error); 130: Ctrl-C. The dataset written
    so far stays in ``output`` in the last two cases.
    """
    from dem_core import SceneError, SimulationError
    from dem_core.errors import DatasetError, OutputError, Terminated

    try:
        return 0, run_scene_file(path, output, overrides=overrides, threads=threads, progress=progress,
                                 from_checkpoint=from_checkpoint, resume=resume)
    except SceneError as exc:
        if getattr(exc, "during_run", False):      # raised by a phase of a run already going
            print(f"{prog}: stopped: {exc}\n(the dataset written so far is in {output})", file=sys.stderr)
            return 3, None
        print(f"{prog}: invalid scene: {exc}", file=sys.stderr)
        return 2, None
    except DatasetError as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 2, None
    except OutputError as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return (3 if getattr(exc, "during_run", False) else 2), None
    except SimulationError as exc:
        print(f"{prog}: stopped: {exc}\n(the dataset written so far is in {output})", file=sys.stderr)
        return 3, None
    except Terminated:
        print(f"\n{prog}: terminated (SIGTERM); the dataset so far is in {output}", file=sys.stderr)
        return 143, None
    except KeyboardInterrupt:
        print(f"\n{prog}: interrupted; the dataset so far is in {output}", file=sys.stderr)
        return 130, None


def cmd_demo(args):
    from grainlab._args import _preset_path, positive_threads

    positive_threads("--threads", args.threads)
    from dem_core.checks import output_folder

    out_dir = output_folder(args.output, "the demo's dataset and report")
    nc = os.path.join(out_dir, "demo.nc")
    rc, _ = run_for_cli("grainlab demo", _preset_path("demo"), nc, overrides=args.set, threads=args.threads,
                        progress=not args.quiet)
    if rc:
        return rc
    report = os.path.join(out_dir, "report")
    try:
        from postprocess.report import make_report
    except ImportError:
        make_report = None
    if make_report is not None and not args.no_report:
        cmd = "grainlab report " + nc + " -o " + report
        make_report([nc], report, command=cmd)
        print(f"report: {os.path.join(report, 'README.md')}")
    print(f"dataset: {nc}")
    return 0


def register(sub):
    from grainlab._args import threads_arg

    p = sub.add_parser("demo", help="prepare, consolidate and shear a small sample; write dataset and report")
    p.add_argument("-o", "--output", default="demo", help="output folder (default demo/)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a value of the demo scene (repeatable)")
    p.add_argument("--threads", type=threads_arg, default=None,
                   help='threads: a number or "auto" (default: the preset\'s, "auto")')
    p.add_argument("--no-report", action="store_true", help="skip the report")
    p.add_argument("-q", "--quiet", action="store_true")
    p.set_defaults(func=cmd_demo)
