"""Batch scaling of ``robofish_mj.openloop.simulate_batch`` (mujoco.rollout with the native hydrodynamics callback):
the same batch on 1 and on N threads, alternately, several rounds, medians and the median of the rounds' ratios.

Two controls in the same rounds:

* **processes**: the machine's own ceiling for this very work. N processes (the native callback installed, one
  thread each) take the same fish one at a time from a shared counter, as the rollout's thread pool hands out its
  jobs, and roll each out; one of those processes alone doing all the fish (the same per-fish calls) over the N
  at once, each timed from the parent's "go" to the last "done". Processes share nothing but the machine; where threads and processes agree, the code loses nothing to
  sharing a process, and what is left below N is the machine's (two busy cores each running slower than one
  alone, or a fish's length of waiting at the end when one core ran slower).
* **bare**: bare MuJoCo (the default fish with no callback, its own fluid step) through ``mujoco.rollout`` on the
  same numbers of threads and fish.

Timed: the rollout call alone (``mujoco.rollout.rollout``, the call simulate_batch times as
``FishRun.trajectory.wall_time_s``), not the model compilation or the trajectory reconstruction after it, in
wall time and in the process's CPU time. The two clocks split each ratio into where it goes:
ratio = (CPU per step on 1 / CPU per step on N) x (cores busy on N / cores busy on 1), with cores busy = CPU time
/ wall time. Code that serialises (a lock, a thread idle at the end) shows as fewer than N cores busy; a machine
whose cores slow each other down (shared caches, the host's other tenants, a lower clock with both cores on) shows
as more CPU time per step. Fish: the default params, forward gait, amplitude scales spread over [0.6, 1.4] (so
no two fish are the same run).

    .venv/bin/python benchmarks/batch_scaling.py [--fish 8,16] [--duration 2] [--repeats 7] [--threads 1,2]
        [--no-processes]

Columns: steps/s (all fish, the median round) 1-way (one thread; one process for the processes) and N-way, ratio
(median of the rounds' 1-way / N-way wall times), busy 1 and busy N (cores busy: CPU s / wall s), CPU/step (the
N-way run's CPU time over the 1-way run's, same work: 1.00 when running side by side costs the cores nothing).
Each column is a median of its own, so ratio = busy N / busy 1 / CPU/step holds per round, not across columns.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

from robofish_mj import openloop
from robofish_mj.commands.bench import _rollout_clocks, _rollout_setup, _scaling


def amplitude_scales(nfish: int) -> list:
    return list(np.linspace(0.6, 1.4, nfish))


_CLOCKS: list = []  # (wall s, CPU s) of each rollout call since it was last cleared


def _timed_rollouts() -> None:
    """Wrap mujoco.rollout.rollout (a module attribute, looked up at each call by simulate_batch) so that
    every call's wall and process CPU time are recorded in _CLOCKS."""
    from mujoco import rollout

    inner = rollout.rollout

    def timed(*args, **kwargs):
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            return inner(*args, **kwargs)
        finally:
            _CLOCKS.append((time.perf_counter() - t0, time.process_time() - c0))

    rollout.rollout = timed


def rollout_clocks(nfish: int, duration: float, nthread: int) -> tuple:
    """(wall s, CPU s) of simulate_batch's rollout calls for ``nfish`` fish on ``nthread`` threads."""
    _CLOCKS.clear()
    openloop.simulate_batch(amplitude_scales=amplitude_scales(nfish), duration=duration, nthread=nthread)
    return tuple(sum(c) for c in zip(*_CLOCKS))


def bare_clocks(setup, nfish: int, nthread: int) -> tuple:
    """(wall s, CPU s) of bare MuJoCo's rollout (no callback) of ``nfish`` copies of the forward swim."""
    m, _, state, ctrl = setup
    return _rollout_clocks(m, state, ctrl, nfish=nfish, nthread=nthread)


def _share(conn, counter, nfish: int, duration: float) -> None:
    """One ceiling process. Each time the parent sends True it takes fish by the shared ``counter`` (the next
    unclaimed index, as the rollout's thread pool hands out its jobs) and rolls each out on one thread, as
    simulate_batch's rollout does them (the same controls, the native callback, outputs allocated), until none
    is left; then it sends its CPU time."""
    import mujoco
    from mujoco import rollout

    from robofish_mj import hydro

    m, p, state, _ = _rollout_setup(nstep=1)
    nstep = round(duration / m.opt.timestep)
    ctrl = np.stack([openloop.control_rows(m, p, "forward", nstep, amplitude_scale=a) for a in amplitude_scales(nfish)])
    init = state[None]
    d = mujoco.MjData(m)
    with hydro.installed(m, p, native=True):
        rollout.rollout(m, d, init, ctrl[:1, :10])  # warm: the compiled callback loaded
        conn.send(None)
        while conn.recv():
            c0 = time.process_time()
            while True:
                with counter.get_lock():
                    i = counter.value
                    counter.value = i + 1
                if i >= nfish:
                    break
                rollout.rollout(m, d, init, ctrl[i:i + 1])
            conn.send(time.process_time() - c0)


class Ceiling:
    """``nproc`` processes sharing ``nfish`` fish, kept alive for the rounds (``clocks(k)`` times one go of the
    first k of them: k = 1 is the one-process reference, the same per-fish calls)."""

    def __init__(self, nfish: int, duration: float, nproc: int):
        import multiprocessing as mp

        ctx = mp.get_context("spawn")
        self.counter = ctx.Value("l", 0)
        self.pipes, self.procs = [], []
        try:
            for _ in range(nproc):
                parent, child = ctx.Pipe()
                proc = ctx.Process(target=_share, args=(child, self.counter, nfish, duration), daemon=True)
                proc.start()
                child.close()  # the worker's end: closed here, so a worker that dies reads as EOF, not a hang
                self.pipes.append(parent)
                self.procs.append(proc)
            self._recv_all(self.pipes)  # ready
        except BaseException:
            self.terminate()
            raise

    def _recv_all(self, pipes) -> list:
        try:
            return [pipe.recv() for pipe in pipes]
        except EOFError:
            raise SystemExit("batch_scaling.py: a ceiling process died (its traceback is above)") from None

    def clocks(self, k: int) -> tuple:
        """(wall s from "go" to the last "done", the rollout CPU s summed) of the first ``k`` processes."""
        self.counter.value = 0
        t0 = time.perf_counter()
        for pipe in self.pipes[:k]:
            pipe.send(True)
        cpu = sum(self._recv_all(self.pipes[:k]))
        return time.perf_counter() - t0, cpu

    def close(self) -> None:
        for pipe in self.pipes:
            try:
                pipe.send(False)
            except OSError:
                pass
        for proc in self.procs:
            proc.join(timeout=10)
        self.terminate()

    def terminate(self) -> None:
        for proc in self.procs:
            if proc.is_alive():
                proc.terminate()


def _counts(text: str, what: str, example: str, ap) -> list:
    try:
        counts = [int(x) for x in text.split(",")]
    except ValueError:
        ap.error(f"{what} must be whole numbers, comma-separated (e.g. {example}), got {text!r}")
    if min(counts) < 1:
        ap.error(f"{what} must be >= 1, got {text!r}")
    return counts


def main() -> None:
    from robofish_mj import native

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fish", default="8,16", help="batch sizes, comma-separated")
    ap.add_argument("--duration", type=float, default=2.0, help="simulated seconds per fish (at most 10: one rollout call)")
    ap.add_argument("--repeats", type=int, default=7, help="rounds (each: every run once, in turn)")
    ap.add_argument("--threads", default="1,2", help="thread counts: the first is the reference, the last the one timed against it")
    ap.add_argument("--no-processes", action="store_true", help="skip the ceiling (N processes sharing the fish)")
    a = ap.parse_args()
    threads = _counts(a.threads, "--threads", "1,2", ap)
    fish = _counts(a.fish, "--fish", "8,16", ap)
    n = threads[-1]
    if not 0 < a.duration <= openloop.CHUNK_STEPS * 1e-3:
        ap.error(f"--duration must be in (0, {openloop.CHUNK_STEPS * 1e-3:g}] s (one rollout call per batch), got {a.duration:g}")
    if a.repeats < 1 or len(threads) < 2:
        ap.error("--repeats must be >= 1 and --threads at least two counts, e.g. 1,2")
    if min(fish) < n:
        ap.error(f"every --fish size must be >= the last thread count ({n}): the rollout uses at most one thread a fish")
    if not native.available():
        ap.error("needs numba (the native callback; without it simulate_batch runs on one thread): pip install '.[fast]'")
    _timed_rollouts()
    rollout_clocks(2, 0.01, n)  # warm: models, numba cache
    setup = _rollout_setup(nstep=round(a.duration / 1e-3))
    print(f"openloop.simulate_batch rollout, {a.duration:g} s per fish at 1 ms, {a.repeats} rounds, medians; "
          f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at start")
    w = 23
    print(f"{'fish':>5s} {'run':>{w}s} {f'1-way steps/s':>13s} {f'{n}-way steps/s':>13s} {'ratio':>6s} {'busy 1':>6s} "
          f"{f'busy {n}':>6s} {'CPU/step':>8s}  ratio in each round")
    for nfish in fish:
        ceiling = None if a.no_processes else Ceiling(nfish, a.duration, n)
        clocks: dict = {}
        try:
            for _ in range(a.repeats):
                for k in (threads[0], n):
                    clocks.setdefault(("callback", k), []).append(rollout_clocks(nfish, a.duration, k))
                if ceiling is not None:
                    for k in (threads[0], n):
                        clocks.setdefault(("processes", k), []).append(ceiling.clocks(k))
                for k in (threads[0], n):
                    clocks.setdefault(("bare", k), []).append(bare_clocks(setup, nfish, k))
        finally:
            if ceiling is not None:
                ceiling.close()
        steps = nfish * round(a.duration / 1e-3)
        rows = [("callback", "callback, threads"), ("bare", "bare MuJoCo, threads")]
        if ceiling is not None:
            rows.insert(1, ("processes", "callback, processes"))
        for kind, label in rows:
            one, many = clocks[kind, threads[0]], clocks[kind, n]
            sc = _scaling(list(zip(one, many)), steps)  # robofish bench's medians of the rounds
            print(f"{nfish:5d} {label:>{w}s} {steps / statistics.median(x for x, _ in one):13.0f} "
                  f"{steps / statistics.median(x for x, _ in many):13.0f} {sc['speedup_median']:6.2f} "
                  f"{statistics.median(c / x for x, c in one):6.2f} {sc['cores_busy']:6.2f} {sc['cpu_per_step']:8.2f}  "
                  + " ".join(f"{w1 / wn:.2f}" for (w1, _), (wn, _) in zip(one, many)))
        if ceiling is not None:
            eff = [wp / wt for (wp, _), (wt, _) in zip(clocks["processes", n], clocks["callback", n])]
            print(f"{nfish:5d} {f'{n} threads / {n} processes':>{w}s} {'':>27s} {statistics.median(eff):6.2f} "
                  f"{'':>22s}  " + " ".join(f"{r:.2f}" for r in eff))
    print(f"load average {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()
