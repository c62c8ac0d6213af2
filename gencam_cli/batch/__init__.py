"""Many correspondence sets per run: inputs, workers, JSON Lines, resume, Dask.

A *pair* is one correspondence set (the two views of one frame pair). Its *name* says where it
lives, as :func:`gencam_cli.io.read_correspondences` reads it: ``file.csv``, ``file.h5`` (a
file holding one set) or ``file.h5:/seq3/pair0042`` (one group of a file holding many).

The pieces, each usable alone:

- :func:`expand_inputs` turns what a user typed (paths, quoted globs, directories, HDF5 files
  with many groups) into the ordered list of pair names.
- :func:`process_pair` is the whole per-pair job, run inside a worker: read the pair, call the
  per-pair library function (``task(corr, **options) -> dict``), return its *record*
  ``{"input": name, **result}``. A failure becomes ``{"input": name, "error": "one line"}``,
  so a bad pair never stops the batch.
- :func:`iter_records` runs :func:`process_pair` over all names, in this process
  (``jobs=1``), in a pool of worker processes, or on a Dask cluster, and yields the records in
  input order. Tasks carry only ``(task, name, options)``; at most ``window`` pairs are in
  flight or waiting to be written, so memory stays flat however long the batch.
- :func:`run_batch` writes the records as JSON Lines, one flushed line per pair, and with
  ``resume=True`` skips the pairs already in the output (:func:`read_previous` cuts a line a
  killed run left half-written).

The package's modules, one responsibility each: :mod:`.inputs` (typed inputs to pair names),
:mod:`.pair` (one pair's job in a worker), :mod:`.running` (the calls, in this process or a
pool, in input order), :mod:`.pool` (worker processes that end with their batch and survive a
dead worker), :mod:`.cluster` (Dask), :mod:`.records` (JSON Lines out, resume, summary),
:mod:`.tasks` (the commands' per-pair tasks, shared classes, the pose table of ``check``).

A record *failed* when it carries ``"error"`` or when its result says ``"pass": false`` (a
``check`` over its limit); a batch with any failed record exits with status 1.
"""

from __future__ import annotations

from ..serialize import dumps_record
from .cluster import _DaskSubmitter
from .inputs import CORRESPONDENCE_SUFFIXES, expand_inputs
from .pair import is_failure, process_pair
from .records import Previous, Summary, iter_jsonl, read_previous, run_batch
from .running import _in_order, default_jobs, iter_records
from .tasks import PoseTable, check_pair, estimate_pair, shared_fits

__all__ = ["CORRESPONDENCE_SUFFIXES", "PoseTable", "Previous", "Summary", "check_pair",
           "default_jobs", "dumps_record", "estimate_pair", "expand_inputs", "is_failure",
           "iter_jsonl", "iter_records", "process_pair", "read_previous", "run_batch",
           "shared_fits"]
