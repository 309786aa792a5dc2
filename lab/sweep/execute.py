"""Running the cases on Dask, the client's side: the ``LocalCluster`` sized to the machine,
the periodic progress line with its ETA, and ``_execute``, which submits the cases, follows the
workers' start events, seeds the dependent cases once their preparing case has finished (or
fails them with its reason), and keeps the manifest up to date. Dask itself is imported only
inside the functions, when a sweep runs."""
from __future__ import annotations

import math
import os
import queue
import time as _time
import traceback
import uuid

from .manifest import _iso
from .worker import EVENT_TOPIC, warm_up

def default_workers(threads_per_case=1, n_cases=None) -> int:
    """Worker processes for this machine: the usable cores divided by the threads per case."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover
        cores = os.cpu_count() or 1
    n = max(1, cores // max(1, int(threads_per_case)))
    return max(1, min(n, n_cases)) if n_cases else n


def local_cluster(workers, threads_per_case=1):
    """A ``LocalCluster`` of ``workers`` processes, one task (case) each, with
    ``NUMBA_NUM_THREADS`` (and the BLAS pools) set to ``threads_per_case``."""
    import dask
    from distributed import LocalCluster

    t = str(int(threads_per_case))
    env = {"NUMBA_NUM_THREADS": t, "OMP_NUM_THREADS": t, "OPENBLAS_NUM_THREADS": t, "MKL_NUM_THREADS": t}
    # a worker that dies (a crash, the OOM killer) is retried once, not three times
    with dask.config.set({"distributed.scheduler.allowed-failures": 1}):
        return LocalCluster(n_workers=int(workers), threads_per_worker=1, processes=True,
                            dashboard_address=":0", env=env, host="127.0.0.1")


def _fmt_seconds(s):
    if s is None or not math.isfinite(s):
        return "?"
    s = int(round(s))
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else (f"{s // 60}m{s % 60:02d}s" if s >= 60 else f"{s}s")


class _Progress:
    """A periodic status line: cases done, running, failed, waiting, elapsed time and ETA.

    The ETA sums, over the cases not finished, the mean wall time of the finished cases of the
    same role (preparing or seeded; before a seeded case has finished, the shear-phase time of
    the prepared ones; unknown, "?", before any case has finished), less what the running ones have already spent,
    and divides by the worker slots (it ignores that seeded cases wait for their preparation).
    """

    def __init__(self, manifest, slots, out, interval=10.0, enabled=True):
        self.m, self.slots, self.out, self.interval, self.enabled = manifest, max(1, slots), out, interval, enabled
        self.t0 = _time.time()
        self.last_line, self.last_time = None, 0.0

    def eta(self):
        cases = self.m.data["cases"]
        done = {True: [], False: []}
        for c in cases:
            if c["status"] == "complete" and not c["reused"] and c["wall_seconds"]:
                done[bool(c["prepares"])].append(c["wall_seconds"])
        mean = {k: (sum(v) / len(v) if v else None) for k, v in done.items()}
        if mean[False] is None:   # no seeded case yet: a seeded case costs a prepared case's shearing
            sh = [c["shear_seconds"] for c in cases if c.get("shear_seconds") and c["prepares"] and not c["reused"]]
            mean[False] = sum(sh) / len(sh) if sh else None
        now, left = _time.time(), 0.0
        for c in cases:
            if c["status"] not in ("pending", "running"):
                continue
            est = mean[bool(c["prepares"])] or mean[not c["prepares"]]
            if est is None:
                return None
            t = self.m.t_started.get(c["name"])
            if c["status"] == "running" and t is not None:
                est = max(0.0, est - (now - t))
            left += est
        return left / self.slots

    def line(self):
        n = self.m.counts()
        total = len(self.m.data["cases"])
        return (f"sweep: {n['complete']}/{total} done, {n['running']} running, {n['failed']} failed, "
                f"{n['pending']} waiting; elapsed {_fmt_seconds(_time.time() - self.t0)}, "
                f"ETA {_fmt_seconds(self.eta()) if n['pending'] + n['running'] else '0s'}")

    def show(self, force=False):
        if not self.enabled:
            return
        line = self.line()
        now = _time.time()
        state = line.split("; elapsed")[0]
        if force or state != self.last_line or now - self.last_time >= self.interval:
            print(line, file=self.out, flush=True)
            self.last_line, self.last_time = state, now


def _execute(plan, outdir, client, todo, man, runner, threads, prog, wait, warm_up_workers=True, resume=True):
    token = uuid.uuid4().hex[:8]
    topic = f"{EVENT_TOPIC}-{token}"
    events = queue.Queue()
    try:
        client.subscribe_topic(topic, lambda ev: events.put(ev))
    except Exception:  # noqa: BLE001 - no events: "running" is then inferred from submission
        topic = None
    todo_names = {c.name for c in todo}
    waiting = {}     # preparing case -> [dependent cases]
    ready = []
    for c in todo:
        if c.prepares or c.seed not in todo_names:
            ready.append(c)
        else:
            waiting.setdefault(c.seed, []).append(c)
    futures = {}

    def submit(c):
        seed = None
        if not c.prepares:
            seed = os.path.join(outdir, plan.case(c.seed).output)
        spec = {"name": c.name, "scene": plan.scene, "overrides": c.overrides,
                "output": os.path.join(outdir, c.output), "from_checkpoint": seed,
                "threads": threads, "log": os.path.join(outdir, c.name + ".log"), "topic": topic or EVENT_TOPIC,
                "resume": resume}
        rec = man.by_name[c.name]
        man.update(c.name, status="pending", error=None, attempts=rec["attempts"] + 1, reused=False)
        fut = client.submit(runner, spec, key=f"grainlab-sweep-{c.name}-{token}", pure=False, retries=0)
        futures[fut] = c

    for c in ready:
        submit(c)
    warm = []
    if waiting and warm_up_workers:
        # the workers idle while the preparing cases run compile the dependents' kernels
        first = next(iter(waiting.values()))[0]
        spec = {"scene": plan.scene, "overrides": first.overrides, "threads": threads}
        for addr in client.nthreads():
            warm.append(client.submit(warm_up, spec, workers=[addr], allow_other_workers=False, pure=False,
                                      key=f"grainlab-sweep-warm-up-{token}-{addr}", priority=-1))
    man.write()
    prog.show(force=True)

    def drain():
        changed = False
        while True:
            try:
                ev = events.get_nowait()
            except queue.Empty:
                return changed
            msg = ev[1] if isinstance(ev, tuple) and len(ev) == 2 else ev
            if isinstance(msg, dict) and msg.get("event") == "start" and msg.get("name") in man.by_name:
                rec = man.by_name[msg["name"]]
                if rec["status"] == "pending":
                    man.update(msg["name"], status="running", started=_iso(msg.get("time")), worker=msg.get("worker"))
                    man.t_started[msg["name"]] = msg.get("time", _time.time())
                    changed = True

    def fail_dependents(name, reason):
        for d in waiting.pop(name, []):
            man.update(d.name, status="failed", error=f"preparation case {name} failed: {reason}",
                       finished=_iso(_time.time()))

    while futures:
        try:
            done, _ = wait(list(futures), timeout=1.0, return_when="FIRST_COMPLETED")
        except TimeoutError:   # distributed.TimeoutError is the builtin one: nothing finished yet
            done = set()
        changed = drain()
        for fut in done:
            c = futures.pop(fut)
            if fut.status == "finished":
                res = fut.result()
            else:
                try:
                    exc = fut.exception()
                    msg = f"{type(exc).__name__}: {exc}"
                    tb = "".join(traceback.format_exception(type(exc), exc, fut.traceback()))
                except Exception as e2:  # noqa: BLE001
                    msg, tb = f"task {fut.status}: {e2}", None
                res = {"status": "failed", "error": msg, "traceback": tb, "finished": _time.time()}
            fut.release()
            rec = man.by_name[c.name]
            upd = {"status": res.get("status", "failed"), "error": res.get("error"),
                   "finished": _iso(res.get("finished")), "wall_seconds": res.get("wall_seconds"),
                   "shear_seconds": res.get("shear_seconds"), "summary": res.get("summary", {})}
            if res.get("traceback"):
                upd["traceback"] = res["traceback"]
            else:
                rec.pop("traceback", None)
            if res.get("started"):
                upd["started"] = _iso(res["started"])
            for k in ("worker", "process"):
                if res.get(k):
                    upd[k] = res[k]
            man.update(c.name, **upd)
            man.t_started.pop(c.name, None)
            if warm and c.name in waiting:
                # the dependents go now: a warm-up not yet started would only delay them
                client.cancel([f for f in warm if not f.done()])
                warm = []
            if upd["status"] == "complete":
                for d in waiting.pop(c.name, []):
                    submit(d)
            else:
                fail_dependents(c.name, upd["error"])
            changed = True
        if changed:
            man.write()
        prog.show()
    for name in list(waiting):   # dependents of a case that never ran (cannot happen; be safe)
        fail_dependents(name, "it did not run")
    if warm:
        client.cancel([f for f in warm if not f.done()])
    drain()
    if topic is not None:
        try:
            client.unsubscribe_topic(topic)
        except Exception:  # noqa: BLE001 - the client may be closing
            pass
    prog.show(force=True)
