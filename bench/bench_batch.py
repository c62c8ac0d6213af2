"""Batch runs: throughput with 1 and 2 worker processes, per-pair overhead, memory vs batch size.

Data: seeded non-central scenes (``simulate("non_central", n=200)``, 0.5 mm-like noise and
10 % outliers), 25 pairs per HDF5 file as groups ``/seqS/pairK`` (the layout of a recorded
rig), read by the workers through ``gencam_cli.io``. The per-pair task is the one
``gencam estimate`` runs for each pair with its defaults (robust when there are enough
correspondences, then refined), with the rig's classes shared by the batch as ``--same-rig``
does.

- *task alone*: the per-pair function on pairs already in memory, in this process.
- *overhead*: a batch's wall time per pair times the workers, minus the task alone: what
  reading, scheduling, ordering and writing JSON Lines cost per pair (in core-ms; on a busy
  machine it also holds the time the batch waited for a core, and can even come out
  negative when the task alone was timed at a busier moment).
- *parent CPU*: what the batch's own process spends per pair with workers (ordering,
  writing, bookkeeping): the serial part that bounds the speed-up.
- *workers busy*: the share of (workers x wall time) the workers spent inside the task
  (near 1: the engine keeps them fed); *CPU per busy s*: the CPU seconds a worker got per
  second inside the task (below 1: the machine gave the batch less than a core per worker).
- *fixed 50 ms CPU*: a task of known cost. Its --jobs 2 speed-up is what the machine gives
  right now: with Linux's autogroup scheduling (``/proc/sys/kernel/sched_autogroup_enabled``)
  a batch and its workers share one session's fair share of the cores, so on a machine busy
  with other sessions --jobs 2 cannot beat --jobs 1, for this task or any other.
- *memory*: tracemalloc peak of this process for growing batches with ``--jobs 1`` (every
  pair computed here), and with ``--jobs 2`` (what the parent holds: window + writer).
"""

from __future__ import annotations

import os
import tempfile
import time

from bench._util import measure, print_table
from gencam_cli import batch, io
from gencam_cli.simulate import simulate

N_RAYS = 200
#: Pairs written. The target is stated for 10,000 pairs; throughput per pair does not depend
#: on the batch length (the memory table shows the engine is flat), so each timed run uses
#: as many of these as fit in ~RUN_SECONDS at --jobs 1, which keeps the bench to a couple of
#: minutes on 2 shared cores.
N_PAIRS = 300
RUN_SECONDS = 12.0
PER_FILE = 25
#: What `gencam estimate` does by default (the library's estimate() defaults to linear only).
CLI_DEFAULTS = {"robust": None, "refine": True}


def make_data(directory: str, n_pairs: int) -> list[str]:
    """Write ``n_pairs`` seeded pairs into HDF5 files of ``PER_FILE`` groups; their names."""
    for k in range(n_pairs):
        sim = simulate("non_central", n=N_RAYS, noise=5e-4, outliers=0.1, seed=k)
        path = os.path.join(directory, f"rec{k // PER_FILE:04d}.h5")
        io.write_correspondences(path, sim.corr, group=f"/seq{k // 100}/pair{k:05d}")
    return batch.expand_inputs([directory])


def _timed_batch(task, names, out, jobs, options):
    """(wall seconds, this process's CPU seconds) of one batch."""
    start, cpu = time.perf_counter(), time.process_time()
    summary = batch.run_batch(task, names, options, out, jobs=jobs)
    seconds, cpu = time.perf_counter() - start, time.process_time() - cpu
    if summary.errors:
        raise RuntimeError(f"{summary.errors} pairs failed in the benchmark: "
                           f"{summary.first_errors}")
    return seconds, cpu


def fixed_cost_task(corr, cpu_ms: float = 50.0) -> dict:
    """A per-pair task of a fixed CPU cost (pure Python), so that the --jobs speed-up it gets
    shows what parallelism the machine gives this batch right now, whatever the estimate
    costs."""
    wall, cpu = time.perf_counter(), time.process_time()
    total, end = 0, time.thread_time() + cpu_ms / 1e3
    while time.thread_time() < end:
        total += sum(range(1000))
    return {"n_rays": len(corr), "total": total, "bench_wall_s": time.perf_counter() - wall,
            "bench_cpu_s": time.process_time() - cpu}


def timed_estimate(corr, **options) -> dict:
    """The estimate task, with the wall and CPU seconds the worker spent in it (for the
    workers' busy share and the CPU share they got from the machine)."""
    wall, cpu = time.perf_counter(), time.process_time()
    result = batch.estimate_pair(corr, **options)
    return {**result, "bench_wall_s": time.perf_counter() - wall,
            "bench_cpu_s": time.process_time() - cpu}


def _worker_shares(out: str, jobs: int, seconds: float):
    """(share of the batch's wall time the workers spent in the task, CPU seconds they got
    per second in the task), from the timings the records carry."""
    records = list(batch.iter_jsonl(out))
    in_task = sum(r.get("bench_wall_s", 0.0) for r in records)
    cpu = sum(r.get("bench_cpu_s", 0.0) for r in records)
    if not in_task:
        return float("nan"), float("nan")
    return in_task / (jobs * seconds), cpu / in_task


def _alone(task, pairs, options) -> float:
    start = time.perf_counter()
    for corr in pairs:
        task(corr, **options)
    return (time.perf_counter() - start) / len(pairs)


def throughput(names, directory):
    """--jobs 1 vs 2 on the estimate task with the rig's classes shared (--same-rig), and the
    task alone with and without classifying each pair."""
    pairs = [io.read_correspondences(n) for n in names[:8]]
    fits, _ = batch.shared_fits(names)
    shared = {"fits": fits, **CLI_DEFAULTS}
    batch.estimate_pair(pairs[0], **shared)  # warm caches and imports
    alone = _alone(batch.estimate_pair, pairs, shared)
    alone_classified = _alone(batch.estimate_pair, pairs[:3], CLI_DEFAULTS)
    n = int(min(len(names), max(20, RUN_SECONDS / alone)))

    out = os.path.join(directory, "out.jsonl")
    _timed_batch(batch.estimate_pair, names[:4], out, 2, shared)  # start the worker server
    rows = []
    load = os.getloadavg()[0]
    runs = [("fixed 50 ms CPU", fixed_cost_task, names[:40], {}, 50e-3),
            ("estimate", timed_estimate, names[:n], shared, alone)]
    for label, task, run_names, options, task_seconds in runs:
        rate1 = None
        for jobs in (1, 2):
            seconds, cpu = _timed_batch(task, run_names, out, jobs, options)
            rate = len(run_names) / seconds
            rate1 = rate1 or rate
            overhead = seconds / len(run_names) * jobs - task_seconds
            busy, cpu_share = _worker_shares(out, jobs, seconds)
            rows.append([label, f"--jobs {jobs}", len(run_names), seconds, rate, rate / rate1,
                         task_seconds * 1e3, overhead * 1e3, cpu / len(run_names) * 1e3,
                         busy, cpu_share])
    print_table(f"batch throughput, non_central pairs of {N_RAYS} correspondences (10 % "
                f"outliers), robust + refine, classes shared (load average {load:.1f} on "
                f"{os.cpu_count()} cores at the start)",
                ["task", "run", "pairs", "seconds", "pairs/s", "speed-up"],
                [r[:6] for r in rows])
    print_table("where the time goes (same runs)",
                ["task", "run", "task alone ms", "overhead core-ms/pair", "parent CPU ms/pair",
                 "workers busy", "CPU per busy s"], [r[:2] + r[6:] for r in rows])
    print_table("the per-pair task alone, in this process",
                ["classes", "ms per pair"],
                [["classified per pair (default)", alone_classified * 1e3],
                 ["shared by the batch (--same-rig / --classify1)", alone * 1e3]])


def cheap_task(corr):
    """A per-pair task of negligible cost, so that the memory table shows the engine's."""
    return {"n_rays": len(corr), "first_origin": corr.view1.origins[0]}


def overhead(names, directory):
    """What the batch costs per pair beyond the task: reading, and the engine itself
    (scheduling, ordering, JSON Lines), with a task of negligible cost."""
    out = os.path.join(directory, "overhead.jsonl")
    names = names[:200]

    def read_all():
        start = time.perf_counter()
        for name in names:
            cheap_task(io.read_correspondences(name))
        return time.perf_counter() - start

    read = min(read_all() for _ in range(3)) / len(names)  # best of 3: a busy machine
    rows = [["read the pair (gencam_cli.io), in this process", read * 1e3]]
    for jobs in (1, 2):
        seconds, cpu = min(_timed_batch(cheap_task, names, out, jobs, {}) for _ in range(3))
        per_pair = seconds / len(names)
        rows.append([f"batch --jobs {jobs}, wall per pair", per_pair * 1e3])
        if jobs == 1:
            rows.append(["batch --jobs 1 minus reading: the engine", (per_pair - read) * 1e3])
        else:
            rows.append(["batch --jobs 2, parent CPU per pair", cpu / len(names) * 1e3])
    print_table(f"per-pair overhead with a negligible task ({len(names)} pairs of "
                f"{N_RAYS} correspondences, HDF5 groups)", ["", "ms"], rows)


def memory(names, directory):
    out = os.path.join(directory, "mem.jsonl")
    names = names[:100]
    rows = []
    for jobs in (1, 2):
        for repeat in (1, 4, 16):
            batch_names = names * repeat  # the same pairs again: a longer batch, same data
            _, seconds, peak = measure(batch.run_batch, cheap_task, batch_names, {}, out,
                                       jobs=jobs, repeat=1)
            rows.append([f"--jobs {jobs}", len(batch_names), seconds,
                         os.path.getsize(out) / 2**20, peak])
    print_table("batch memory: tracemalloc peak of the parent process vs batch length "
                "(the output grows, the peak must not)",
                ["run", "pairs", "seconds", "output MiB", "peak MiB"], rows)


def main():
    with tempfile.TemporaryDirectory(prefix="gencam-bench-batch-") as directory:
        start = time.perf_counter()
        names = make_data(directory, N_PAIRS)
        print(f"{len(names)} pairs written in {time.perf_counter() - start:.1f} s", flush=True)
        throughput(names, directory)
        overhead(names, directory)
        memory(names, directory)


if __name__ == "__main__":
    main()
