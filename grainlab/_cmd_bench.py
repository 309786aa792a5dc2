"""``grainlab bench``: the throughput benchmark (``lab.bench``), written to reports/bench/."""
from __future__ import annotations

import shlex
import sys


def _ints(text):
    return [int(x) for x in str(text).split(",") if x.strip()]


def _words(text):
    return [x.strip() for x in str(text).split(",") if x.strip()]


def register(subparsers):
    p = subparsers.add_parser(
        "bench", help="throughput benchmark: particle-steps/s, time split, scaling, compile time",
        description="Measure the step loop on the reference dense packings (and tiled copies of "
                    "the 11,700-particle one at ~100,000 particles) and write reports/bench/bench.json "
                    "and reports/bench/README.md. With no options it regenerates exactly those files.")
    p.add_argument("--state", action="append", default=[], metavar="FILE",
                   help="a state file (x,y,z,vx,vy,vz,wx,wy,wz; header with 'radius R' and '0<z<H'); "
                        "repeatable (default: dense_3000.csv and dense_11700.csv)")
    p.add_argument("--tiled", action="append", type=int, default=None, metavar="N",
                   help="also a tiled copy of dense_11700 with about N particles (repeatable; default 100000)")
    p.add_argument("--no-tiled", action="store_true", help="no tiled states")
    p.add_argument("--settle", type=int, default=None, metavar="STEPS",
                   help="also time settled copies of the reference packings (and of the tiled "
                        "state), run STEPS steps of the benchmark's law first, 1 thread: the "
                        "sizes at nearly equal contact density (default 20000; 0: none; "
                        "--quick: none)")
    p.add_argument("--tiling", choices=("mirror", "shift"), default="mirror",
                   help="how tiled states are made: mirror images across each seam (default; keeps "
                        "the packing's lateral confinement) or plain shifted copies (free seams)")
    p.add_argument("--million", action="store_true",
                   help="add a tiled state of ~1,000,000 particles (ledger on, 1 and 2 threads, "
                        "3 x 200 steps; several minutes and ~2 GB more)")
    p.add_argument("--threads", type=_ints, default=[1, 2], metavar="T,T", help="thread counts (default 1,2)")
    p.add_argument("--ledger", type=_words, default=["on", "off"], metavar="on,off",
                   help="ledger modes (default on,off)")
    p.add_argument("--warmup", type=int, default=200, help="warm-up steps (default 200)")
    p.add_argument("--repeats", type=int, default=7, help="timed runs per configuration (default 7)")
    p.add_argument("--steps", type=int, default=500, help="steps per timed run (default 500)")
    p.add_argument("--no-compile-probe", action="store_true",
                   help="skip the cold/warm Numba-cache time-to-first-step probes")
    p.add_argument("--quick", action="store_true",
                   help="a short look: 3 x 100 steps, short split, no probes (numbers are rougher)")
    p.add_argument("--patience", type=float, default=900.0, metavar="SECONDS",
                   help="on a shared machine, timed rounds disturbed by other processes are rerun "
                        "after waiting for the CPUs to clear; SECONDS bounds the total waiting "
                        "(default 900; 0: never wait). Their load is recorded either way")
    p.add_argument("--threading-layer", choices=("omp", "tbb", "workqueue"), default=None,
                   help="NUMBA_THREADING_LAYER of the benchmark processes (default: Numba's choice)")
    p.add_argument("--speed-vs-error", action="store_true",
                   help="instead of the throughput benchmark: the speed-against-error study (the demo "
                        "shear test on three independently prepared samples, the three tangential models, "
                        "Courant numbers 1, 0.5, 0.2, 0.1; each C's ensemble means against the spread of "
                        "the samples at the finest; about 90 min with --workers 2 on 2 cores), "
                        "written to reports/speed-vs-error/ (resumes the runs already complete there)")
    p.add_argument("--threading", action="store_true",
                   help="instead of the throughput benchmark: 1 against 2 threads under every Numba "
                        "threading layer that loads (omp, workqueue, tbb), on columns of dense_11700 "
                        "from 100 to 11,700 spheres, and what threads = \"auto\" picks (a few minutes); "
                        "written to reports/bench/threading.md and threading.json")
    p.add_argument("--peer", choices=("liggghts",), default=None,
                   help="instead of the throughput benchmark: the same state on LIGGGHTS (written as an "
                        "input deck with the same law) and on grainlab, alternately, 1 and 2 threads / "
                        "MPI ranks, ledger on and off, with a check that both agree on the physics; "
                        "written to reports/bench/peer.md and peer.json")
    p.add_argument("--peer-steps", type=int, default=20000, metavar="N",
                   help="with --peer: steps per run (default 20000)")
    p.add_argument("--peer-rounds", type=int, default=2, metavar="N",
                   help="with --peer: alternating rounds (default 2)")
    p.add_argument("--against", default=None, metavar="REV",
                   help="instead of the throughput benchmark: this checkout against git revision REV "
                        "(a temporary worktree), the benchmark's scene timed in each alternately, round "
                        "after round, in fresh processes; prints both medians and the ratio, written to "
                        "reports/bench/against.md and against.json (dense_11700 unless --state; "
                        "--threads and --ledger take their first value)")
    p.add_argument("--in-process", action="store_true",
                   help="with --against: both trees' step loops in one fresh process instead, advanced "
                        "in turn from the same state for --rounds rounds (default 30) of --steps steps "
                        "(default 300); the median and quartiles of the per-round speed-up and whether "
                        "both ended in the same state bit for bit. Less noisy on a shared machine; the two "
                        "simulations share the caches (lab/bench/inprocess.py)")
    p.add_argument("--shear", default=None, metavar="DATASET",
                   help="instead of the throughput benchmark: the start of the shear phase of a complete "
                        "shear-box run, re-run from its consolidated sample with its own scene, at each "
                        "--threads count alternately in fresh processes (--rounds, default 3; "
                        "--shear-steps steps each); steps/s, speed-up and the projected shear time, "
                        "written to reports/bench/shear_threads.md and shear_threads.json")
    p.add_argument("--shear-steps", type=int, default=25000, metavar="N",
                   help="with --shear: shear steps per timed process (default 25000)")
    p.add_argument("--rounds", type=int, default=5, metavar="N",
                   help="with --against: alternating rounds (default 5; with --shear: 3)")
    p.add_argument("--workers", type=int, default=1, metavar="N",
                   help="with --speed-vs-error: cases run at once (default 1, so that wall times compare)")
    p.add_argument("-o", "--out", default=None, metavar="DIR",
                   help="output folder (default: reports/bench, or reports/speed-vs-error with "
                        "--speed-vs-error, in the current directory)")
    p.set_defaults(func=cmd_bench)


def _command(args) -> str:
    parts = ["grainlab", "bench"]
    for s in args.state:
        parts += ["--state", s]
    if args.no_tiled:
        parts.append("--no-tiled")
    if args.settle is not None:
        parts += ["--settle", str(args.settle)]
    for n in args.tiled or []:
        parts += ["--tiled", str(n)]
    if args.tiling != "mirror":
        parts += ["--tiling", args.tiling]
    if args.million:
        parts.append("--million")
    if args.threads != [1, 2]:
        parts += ["--threads", ",".join(map(str, args.threads))]
    if args.ledger != ["on", "off"]:
        parts += ["--ledger", ",".join(args.ledger)]
    for name, default in (("warmup", 200), ("repeats", 7), ("steps", 500)):
        if getattr(args, name) != default:
            parts += [f"--{name}", str(getattr(args, name))]
    if args.no_compile_probe:
        parts.append("--no-compile-probe")
    if args.quick:
        parts.append("--quick")
    if args.threading_layer:
        parts += ["--threading-layer", args.threading_layer]
    if args.patience != 900.0:
        parts += ["--patience", f"{args.patience:g}"]
    if args.out:
        parts += ["--out", args.out]
    return " ".join(shlex.quote(p) for p in parts)


def cmd_speed_vs_error(args):
    from lab import speed_error

    if args.workers < 1:
        print("grainlab bench: --workers must be at least 1", file=sys.stderr)
        return 2
    command = "grainlab bench --speed-vs-error"
    if args.workers != 1:
        command += f" --workers {args.workers}"
    if args.out:
        command += f" --out {shlex.quote(args.out)}"
    speed_error.run(args.out or speed_error.OUTDIR, workers=args.workers, command=command)
    return 0


def cmd_threading(args):
    import os

    from lab import bench_threads
    from dem_core.checks import output_folder

    state = _one_state(args, "grainlab bench --threading")
    if state is None:
        return 2
    out_dir = output_folder(args.out or os.path.join("reports", "bench"), "the threading benchmark")
    command = "grainlab bench --threading" + "".join(f" --state {shlex.quote(s)}" for s in args.state)
    if args.out:
        command += f" --out {shlex.quote(args.out)}"
    repeats = args.repeats if args.repeats != 7 else 5
    out = bench_threads.run_threading_bench(state, repeats=repeats)
    out["command"] = command
    text = bench_threads.render_markdown(out, command)
    _write_report(out_dir, "threading", out, text)
    return 0 if out["ok"] else 1


def _write_report(out_dir, name, out, text):
    """``<name>.json`` and ``<name>.md`` in ``out_dir``, and the markdown on stdout."""
    import json
    import os

    with open(os.path.join(out_dir, name + ".json"), "w") as fh:
        json.dump(out, fh, indent=1)
    with open(os.path.join(out_dir, name + ".md"), "w") as fh:
        fh.write(text)
    sys.stdout.write(text)


def _one_state(args, prog):
    import os

    from lab import bench

    if args.state:
        if not os.path.isfile(args.state[0]):
            print(f"{prog}: --state {args.state[0]}: no such file", file=sys.stderr)
            return None
        return args.state[0]
    ref = bench.reference_dir()
    if ref is None:
        print(f"{prog}: the reference packings are not found (set GRAINLAB_BENCH_DATA to the folder "
              "holding dense_11700.csv, or pass --state FILE)", file=sys.stderr)
        return None
    return os.path.join(ref, bench.ACCEPTANCE_STATE + ".csv")


def cmd_peer(args):
    import os

    from lab import bench, peer_liggghts
    from dem_core.checks import output_folder

    prog = "grainlab bench --peer liggghts"
    for name in ("peer_steps", "peer_rounds"):
        if getattr(args, name) < 1:
            print(f"{prog}: --{name.replace('_', '-')} {getattr(args, name)}: must be >= 1", file=sys.stderr)
            return 2
    path = _one_state(args, prog)
    if path is None:
        return 2
    out_dir = output_folder(args.out or os.path.join("reports", "bench"), "the peer benchmark")
    command = prog + "".join(f" --state {shlex.quote(s)}" for s in args.state)
    if args.peer_steps != 20000:
        command += f" --peer-steps {args.peer_steps}"
    if args.peer_rounds != 2:
        command += f" --peer-rounds {args.peer_rounds}"
    if args.threads != [1, 2]:
        command += " --threads " + ",".join(map(str, args.threads))
    if args.ledger != ["on", "off"]:
        command += " --ledger " + ",".join(args.ledger)
    if args.out:
        command += f" --out {shlex.quote(args.out)}"
    state = bench.load_state(path)
    out = peer_liggghts.run_peer(state, os.path.join(out_dir, "liggghts-deck"), steps=args.peer_steps,
                                 rounds=args.peer_rounds, threads=args.threads, ledger=args.ledger)
    out["command"] = command
    text = peer_liggghts.render_markdown(out, command)
    _write_report(out_dir, "peer", out, text)
    return 0 if out["agree"] in (True, None) else 1


def cmd_against(args):
    import os

    from dem_core.checks import output_folder
    from lab.bench import lockstep, repo_root

    prog = f"grainlab bench --against {args.against}"
    if args.rounds < 1:
        print(f"{prog}: --rounds {args.rounds}: must be >= 1", file=sys.stderr)
        return 2
    path = _one_state(args, prog)
    if path is None:
        return 2
    out_dir = output_folder(args.out or os.path.join("reports", "bench"), "the lockstep benchmark")
    inproc = bool(getattr(args, "in_process", False))
    rounds = 30 if inproc and args.rounds == 5 else args.rounds
    try:
        res = lockstep.against(args.against, repo_root(), path, rounds=rounds,
                               threads=args.threads[0], ledger=args.ledger[0], warmup=args.warmup,
                               steps=300 if args.steps == 500 else args.steps,
                               repeats=3 if args.repeats == 7 else args.repeats, in_process=inproc)
    except Exception as exc:  # noqa: BLE001 - a bad revision or a failed tree: say which
        print(f"{prog}: {exc}", file=sys.stderr)
        return 2
    command = prog + (" --in-process" if inproc else "") + "".join(
        f" --state {shlex.quote(s)}" for s in args.state) + (
        f" --rounds {args.rounds}" if args.rounds != 5 else "")
    res["command"] = command
    if inproc:
        from lab.bench import inprocess

        _write_report(out_dir, "against-inprocess", res, inprocess.render(res) + "\n")
    else:
        _write_report(out_dir, "against", res, lockstep.render(res) + "\n")
    return 0


def cmd_shear_threads(args):
    import os

    from dem_core.checks import output_folder
    from lab.bench import shear_threads

    prog = f"grainlab bench --shear {args.shear}"
    rounds = 3 if args.rounds == 5 else args.rounds
    if rounds < 1 or args.shear_steps < 1 or not args.threads or min(args.threads) < 1:
        print(f"{prog}: --rounds, --shear-steps and --threads must be positive", file=sys.stderr)
        return 2
    if not os.path.isfile(args.shear):
        print(f"{prog}: no such file", file=sys.stderr)
        return 2
    out_dir = output_folder(args.out or os.path.join("reports", "bench"), "the shear-state benchmark")
    try:
        out = shear_threads.run(args.shear, threads=args.threads, rounds=rounds, steps=args.shear_steps)
    except (ValueError, KeyError, RuntimeError) as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 2
    command = prog + (" --threads " + ",".join(map(str, args.threads)) if args.threads != [1, 2] else "")
    command += (f" --rounds {rounds}" if rounds != 3 else "") + (
        f" --shear-steps {args.shear_steps}" if args.shear_steps != 25000 else "")
    out["command"] = command
    _write_report(out_dir, "shear_threads", out, shear_threads.render(out, command))
    return 0


def cmd_device(args):
    """``--device cuda``: the device against the CPU path of this commit (``lab.bench.device``)."""
    from lab.bench import device

    tiled = [] if args.no_tiled else list(args.tiled or [100_000, 1_000_000])
    ledgers = [m for m in args.ledger if m in ("on", "off")] or ["on", "off"]
    quick = dict(warmup=20, steps=50, repeats=3) if args.quick else dict(warmup=50, steps=args.steps // 2 or 1,
                                                                        repeats=min(args.repeats, 5))
    print("grainlab bench --device cuda: particle-steps per second on the device and on this CPU")
    device.run(states=args.state, tiled=tiled, ledgers=ledgers, out_dir=args.out or "reports/bench", **quick)
    print(f"written to {args.out or 'reports/bench'}/cuda.md and cuda.json")
    return 0


def cmd_bench(args):
    from lab.bench import BenchOptions, Protocol, run_benchmark

    if args.speed_vs_error:
        return cmd_speed_vs_error(args)
    if args.threading:
        return cmd_threading(args)
    if args.peer:
        return cmd_peer(args)
    if args.against:
        return cmd_against(args)
    if args.shear:
        return cmd_shear_threads(args)
    if getattr(args, "device", None) == "cuda":
        return cmd_device(args)

    for mode in args.ledger:
        if mode not in ("on", "off", "on-nopp"):
            print(f"grainlab bench: --ledger {mode!r}: expected on, off or on-nopp", file=sys.stderr)
            return 2
    if not args.threads or min(args.threads) < 1:
        print("grainlab bench: --threads needs positive thread counts", file=sys.stderr)
        return 2
    proto = Protocol(warmup=args.warmup, repeats=args.repeats, steps=args.steps)
    if args.quick:
        proto = Protocol(warmup=min(args.warmup, 50), repeats=3, steps=min(args.steps, 100),
                         split_blocks=2, split_steps=25, rebuild_repeats=3)
    tiled = [] if args.no_tiled else list(args.tiled or [100000])
    if args.million:
        tiled.append(1000000)
    from lab.bench import SETTLE_STEPS

    settle = args.settle if args.settle is not None else (0 if args.quick else SETTLE_STEPS)
    if settle < 0:
        print(f"grainlab bench: --settle {settle}: expected a number of steps >= 0", file=sys.stderr)
        return 2
    opts = BenchOptions(states=list(args.state), tiled=tiled, settle=settle, threads=list(args.threads),
                        ledger=list(args.ledger), compile_probe=not (args.no_compile_probe or args.quick),
                        protocol=proto, tiling=args.tiling,
                        large_protocol=Protocol(warmup=proto.warmup, repeats=3, steps=200,
                                                split_blocks=2, split_steps=50, rebuild_repeats=3),
                        out_dir=args.out, command=_command(args), patience=max(0.0, args.patience), threading_layer=args.threading_layer,
                        skip_when_busy=True)
    if args.million:
        opts.large_ledger = ["on"]
    try:
        out = run_benchmark(opts)
    except FileNotFoundError as exc:
        print(f"grainlab bench: {exc}", file=sys.stderr)
        return 2
    sys.stdout.write(out["markdown"])
    return 0
