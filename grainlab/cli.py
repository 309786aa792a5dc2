"""``grainlab`` command line: run, verify, report, bench, sweep, vtk."""
from __future__ import annotations

import argparse
import sys

from grainlab._args import _preset_path, positive_int, positive_threads, threads_arg  # noqa: F401 - API


def cmd_run(args):
    from grainlab._cmd_shear import run_for_cli

    positive_threads("--threads", args.threads)
    path = _preset_path(args.scene)
    if path is None:
        print(f"grainlab run: no scene file or preset named {args.scene!r}", file=sys.stderr)
        return 2
    rc, _ = run_for_cli("grainlab run", path, args.output, overrides=args.set, threads=args.threads,
                        progress=not args.quiet, from_checkpoint=args.from_checkpoint, resume=args.resume)
    return rc


def cmd_verify(args):
    from dem_core.time_step import check_courant
    from lab.verification import closure_convergence, run_verification

    if args.courant is not None:
        check_courant(args.courant)
    if args.closure:
        if _preset_path(args.closure) is None:
            from dem_core.errors import SceneError

            raise SceneError(f"--closure {args.closure!r}: no scene file or preset of that name")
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
    p.add_argument("--threads", type=threads_arg, default=None,
                   help='threads: a number or "auto" (default: the scene\'s; presets say "auto")')
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.add_argument("--from", dest="from_checkpoint", default=None, metavar="DATASET",
                   help="shear-box scenes: start shearing from the sample prepared in DATASET")
    p.add_argument("--resume", action="store_true",
                   help="shear-box scenes: carry on the run in -o OUTPUT from its last checkpoint, in the "
                        "phase it stopped in (every 5 min while preparing, every shear frame while "
                        "shearing; the same scene and --set values; a complete run is only reported, a "
                        "dataset with no shear checkpoint is run from the beginning)")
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

    for name in DEVICE_COMMANDS:
        if name in sub.choices:
            sub.choices[name].add_argument(
                "--device", choices=("cpu", "cuda"), default=None,
                help="where the step loop runs: cpu (default) or cuda (an NVIDIA GPU; needs "
                     "pip install \"grainlab[cuda]\"; NUMBA_ENABLE_CUDASIM=1 runs it on Numba's "
                     "CUDA simulator); overrides simulation.device of the scenes")

    args = parser.parse_args(argv)
    _show_warnings_plainly()
    return run_command(args)


#: the commands that build simulations, and so take --device
DEVICE_COMMANDS = ("run", "verify", "demo", "bench", "sweep")


def _use_device(args) -> None:
    """``--device``: the process default of every simulation this command builds (and of its
    worker processes), checked before anything runs."""
    import os

    device = getattr(args, "device", None)
    if device is None:
        return
    if device == "cuda":
        from dem_core.cuda import require_cuda

        require_cuda()
    os.environ["GRAINLAB_DEVICE"] = device


def run_command(args) -> int:
    """The one error path of every subcommand: a user error is one line
    ``grainlab <cmd>: <what is wrong>`` and exit status 2; a run the watchdog or a write error
    stopped, 3; Ctrl-C 130 and SIGTERM 143 (the dataset closed, saying so); anything else is a
    bug in grainlab: its traceback, a line saying so, and 1."""
    import signal
    import traceback

    from dem_core.errors import (DatasetError, OutputError, SceneError, SimulationError, Terminated,
                                 UsageError)

    from dem_core.runner import STOP, request_stop

    prog = f"grainlab {args.command}"

    def on_signal(signum, frame):
        request_stop(signum)         # a run also stops at its next sample, should this be lost
        raise Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()

    STOP["signal"] = None
    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGTERM, signal.SIGINT)
                if signal.getsignal(sig) is not signal.SIG_IGN}
    try:
        _use_device(args)
        return args.func(args)
    except SceneError as exc:
        if getattr(exc, "during_run", False):      # raised by a phase of a run already going
            print(f"{prog}: stopped: {exc}", file=sys.stderr)
            return 3
        print(f"{prog}: invalid scene: {exc}", file=sys.stderr)
        return 2
    except (DatasetError, UsageError) as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 2
    except OutputError as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 3 if getattr(exc, "during_run", False) else 2
    except SimulationError as exc:
        print(f"{prog}: stopped: {exc}", file=sys.stderr)
        return 3
    except Terminated:
        print(f"\n{prog}: terminated (SIGTERM)", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print(f"\n{prog}: interrupted", file=sys.stderr)
        return 130
    except Exception:  # noqa: BLE001 - the last resort: a bug, said to be one
        traceback.print_exc()
        print(f"{prog}: internal error: this is a bug in grainlab, not a problem with your input; "
              "please report it with the traceback above", file=sys.stderr)
        return 1
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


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
