"""Batches under faults: a corrupt file anywhere in the inputs, and a ``--jobs 2`` batch killed
mid-run (SIGINT, SIGKILL) then resumed.

The killed batch runs in a process of its own (a small script calling
:func:`gencam_cli.batch.run_batch` with a task that takes a known time per pair, so that the
kill lands mid-run on any machine); its workers are found from ``/proc`` while it runs, and
must all be gone soon after it is, even while it is an unreaped zombie (the test does not
reap it until it has looked).
"""

from __future__ import annotations

import json
import os
import re
import signal
import struct
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import h5py
import pytest
from _cli import sigint_default

from gencam_cli import batch, io
from gencam_cli.simulate import simulate

linux_only = pytest.mark.skipif(not os.path.isdir("/proc/self/task"),
                                reason="finds the workers through /proc (Linux)")

N_PAIRS = 80

#: The batch script: each pair takes PAIR_SECONDS in a worker; `--resume` as second argument.
CHILD = textwrap.dedent(f"""
    import sys, time
    from gencam_cli import batch
    from gencam_cli.rays import CorrespondenceSet, RaySet
    import numpy as np

    def read(name):
        k = int(name[1:])
        rays = RaySet.from_origins(np.zeros((k + 1, 3)), np.tile([0.0, 0.0, 1.0], (k + 1, 1)))
        return CorrespondenceSet(rays, rays, name=name)

    def task(corr):
        time.sleep(0.04)
        return {{"n": len(corr)}}

    if __name__ == "__main__":
        names = [f"p{{k:03d}}" for k in range({N_PAIRS})]
        batch.run_batch(task, names, {{}}, sys.argv[1], jobs=2, window=8, read=read,
                        resume=len(sys.argv) > 2)
""")


def _children() -> dict[int, list[int]]:
    """Every process's children, from /proc."""
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_bytes()
        except OSError:
            continue
        ppid = int(stat[stat.rindex(b")") + 2:].split()[1])
        children.setdefault(ppid, []).append(int(entry))
    return children


def _descendants(pid: int) -> set[int]:
    tree, found, todo = _children(), set(), [pid]
    while todo:
        for child in tree.get(todo.pop(), []):
            if child not in found:
                found.add(child)
                todo.append(child)
    return found


def _alive(pid: int) -> bool:
    """Running (not ended, not a zombie)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_bytes()
    except OSError:
        return False
    return stat[stat.rindex(b")") + 2:][:1] not in (b"Z", b"X")


def _wait_for(condition, timeout: float, step: float = 0.05) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(step)
    return condition()


def _lines(path: Path) -> list[bytes]:
    return path.read_bytes().splitlines(keepends=True) if path.exists() else []


@linux_only
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL], ids=["SIGINT", "SIGKILL"])
def test_killed_batch_leaves_no_worker_and_resumes_to_one_record_each(tmp_path, sig):
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    out = tmp_path / "out.jsonl"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    child = subprocess.Popen([sys.executable, str(script), str(out)], cwd=tmp_path, env=env,
                             stderr=subprocess.PIPE, preexec_fn=sigint_default)
    try:
        assert _wait_for(lambda: len(_lines(out)) >= 6, timeout=60), \
            f"the batch wrote no records: {child.stderr.read().decode() if child.poll() else ''}"
        workers = _descendants(child.pid)
        assert len(workers) >= 2, "expected the fork server and its workers"
        child.send_signal(sig)
        if sig == signal.SIGINT:
            assert child.wait(timeout=30) != 0  # interrupted, not finished
        else:
            # Not reaped: the batch stays a zombie while its workers must notice it is gone.
            assert _wait_for(lambda: not _alive(child.pid), timeout=10)
        assert _wait_for(lambda: not any(_alive(p) for p in workers), timeout=10), \
            f"workers outlive their batch: {[p for p in workers if _alive(p)]}"
    finally:
        if child.poll() is None:
            child.kill()
        child.wait()
        child.stderr.close()
    written = len(_lines(out))
    assert written < N_PAIRS, "the batch finished before it was killed: the test proved nothing"

    resumed = subprocess.run([sys.executable, str(script), str(out), "--resume"], cwd=tmp_path,
                             env=env, capture_output=True, timeout=120)
    assert resumed.returncode == 0, resumed.stderr.decode()
    records = [json.loads(line) for line in _lines(out)]
    assert [r["input"] for r in records] == [f"p{k:03d}" for k in range(N_PAIRS)]
    assert all(r == {"input": f"p{k:03d}", "n": k + 1} for k, r in enumerate(records))


def _write_pairs(path: Path, n: int) -> list[str]:
    """An HDF5 file of ``n`` small correspondence sets ``/seq0/pairK``; their names."""
    with h5py.File(path, "w") as f:
        for k in range(n):
            corr = simulate("central", n=20, seed=k).corr
            for view, rays in (("view1", corr.view1), ("view2", corr.view2)):
                f[f"seq0/pair{k}/{view}/origins"] = rays.origins
                f[f"seq0/pair{k}/{view}/directions"] = rays.directions
    return [f"{path}:/seq0/pair{k}" for k in range(n)]


def _break_group_listing(path: Path) -> None:
    """Point the last local heap of the file (the names of its deepest group's members) past
    the end of the file: the file opens, but visiting its groups fails in the HDF5 library.

    A local heap (HDF5 file format, version 0 groups, h5py's default) is the signature
    ``HEAP``, version and reserved bytes (4), the data segment's size and free-list offset
    (8 bytes each), then the data segment's address (8 bytes, little-endian).
    """
    data = bytearray(path.read_bytes())
    heap = [m.start() for m in re.finditer(b"HEAP", data)][-1]
    data[heap + 24: heap + 32] = struct.pack("<Q", 2 ** 40)
    path.write_bytes(bytes(data))


def ray_count(corr) -> dict:
    return {"n_rays": len(corr)}


@pytest.mark.parametrize("jobs", [1, 2])
def test_a_file_whose_group_listing_fails_is_one_error_record(tmp_path, jobs):
    """Inputs before and after a corrupt HDF5 file (its group visit fails) are all answered;
    the corrupt one is one error record, and the batch goes on."""
    data = tmp_path / "data"
    data.mkdir()
    first = _write_pairs(data / "a.h5", 2)
    broken = data / "b.h5"
    _write_pairs(broken, 3)
    _break_group_listing(broken)
    with pytest.raises(Exception):  # noqa: B017 - what the HDF5 library raises is its own
        io.correspondence_groups(str(broken))
    last = _write_pairs(data / "c.h5", 2)

    names = batch.expand_inputs([str(data)])
    assert names == first + [str(broken)] + last
    out = tmp_path / "out.jsonl"
    summary = batch.run_batch(ray_count, names, {}, str(out), jobs=jobs)
    records = [json.loads(line) for line in _lines(out)]
    assert [r["input"] for r in records] == names
    errors = [r for r in records if "error" in r]
    assert [r["input"] for r in errors] == [str(broken)]
    assert errors[0]["error"] and "\n" not in errors[0]["error"]
    assert all(r["n_rays"] == 20 for r in records if "error" not in r)
    assert (summary.done, summary.errors) == (len(names), 1)
