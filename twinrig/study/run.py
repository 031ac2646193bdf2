"""Running a study: the points a folder still lacks, in process or on a Dask cluster.

Where a point runs is a choice of executor, never of result: every executor calls
:func:`twinrig.study.points.evaluate_chunk` on the same (index, values) pairs, and the rows
are written in the order they finish but tabled in point order.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from models.errors import ParameterError, TwinrigError
from models.validate import positive_int
from twinrig.study.folder import StudyFolder
from twinrig.study.points import evaluate_chunk
from twinrig.study.spec import Study

Items = list[tuple[int, dict[str, Any]]]


@dataclass(frozen=True)
class SweepResult:
    """What one ``twinrig sweep`` session did.

    Attributes:
        folder: the results folder. rows: every point's row, by index (old and new).
        computed: points computed in this session. reused: points read back from the folder.
        wall_time: this session's wall time, s. complete: every point has its row.
        executor: ``in-process``, ``local dask cluster (N workers)`` or ``dask tcp://...``.
    """

    folder: Path
    rows: Mapping[int, Mapping[str, Any]]
    computed: int
    reused: int
    wall_time: float
    complete: bool
    executor: str


def _fmt_time(s: float) -> str:
    if not math.isfinite(s):
        return "?"
    s = int(round(s))
    return f"{s // 3600}h{s // 60 % 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


class SweepProgress:
    """Points done, rate and time left, shown by the project's one progress display
    (:class:`twinrig.report.Progress`: a tqdm bar on a terminal, plain lines otherwise — at
    most one every ``every`` seconds, and the last)."""

    def __init__(self, total: int, already: int, stream: TextIO | None = None,
                 every: float = 5.0) -> None:
        from twinrig.report import Progress

        self.total, self.done, self._start_done = total, already, already
        self.t0 = time.perf_counter()
        self._display = Progress("sweep", stream=stream, step=0.1, gap=every, interval=every)
        self._display.update(self.fraction, self.line())

    @property
    def fraction(self) -> float:
        return self.done / self.total if self.total > 0 else 1.0

    def rate(self) -> float:
        dt = time.perf_counter() - self.t0
        n = self.done - self._start_done
        return n / dt if dt > 0 and n > 0 else math.nan

    def line(self) -> str:
        r = self.rate()
        left = (self.total - self.done) / r if r > 0 else math.nan
        return f"{self.done}/{self.total} points, {r:.3g} points/s, {_fmt_time(left)} left"

    def update(self, n: int) -> None:
        self.done += n
        self._display.update(self.fraction, self.line())

    def close(self) -> None:
        if self.done >= self.total:
            self._display.done(self.line())
        else:
            self._display.close()


def chunks(items: Items, size: int) -> Iterator[Items]:
    for k in range(0, len(items), size):
        yield items[k:k + size]


# ------------------------------------------------------------------------------ executors
#: points per in-process chunk when batching (a chunk's points that share a plan are rolled
#: out together; the rows are written as each chunk finishes)
IN_PROCESS_CHUNK = 16


def _in_process(study: Study, todo: Items, emit: Callable[[list[dict[str, Any]]], None],
                batch: bool) -> None:
    for chunk in chunks(todo, IN_PROCESS_CHUNK if batch else 1):
        emit(evaluate_chunk(study.source, chunk, batch))


def _distributed() -> Any:
    try:
        import distributed
    except ImportError:
        raise TwinrigError("--workers and --scheduler need dask.distributed, which is not "
                           "installed: pip install 'twinrig[cluster]'") from None
    return distributed


def _on_dask(study: Study, todo: Items, emit: Callable[[list[dict[str, Any]]], None],
             client: Any, n_workers: int, batch: bool) -> None:
    distributed = _distributed()
    # a few chunks per worker at a time: small enough to balance, large enough that a task's
    # overhead (tens of ms on the scheduler) stays small beside its points
    size = max(1, min(16, len(todo) // max(1, 4 * n_workers)))
    futures = [client.submit(evaluate_chunk, study.source, c, batch, pure=False)
               for c in chunks(todo, size)]
    try:
        for fut in distributed.as_completed(futures):
            emit(fut.result())
    finally:
        for f in futures:
            f.cancel()


def _connect(workers: int | None, scheduler: str | None) -> tuple[Any, Any, str, int]:
    """(client, cluster or None, description, worker count)."""
    distributed = _distributed()
    if scheduler is not None:
        if not isinstance(scheduler, str) or not scheduler.startswith(("tcp://", "tls://")):
            raise ParameterError(f"--scheduler must be an address tcp://HOST:PORT, got {scheduler!r}")
        try:
            client = distributed.Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as e:
            raise TwinrigError(f"--scheduler {scheduler}: cannot reach the Dask scheduler ({e})") \
                from None
        n = max(1, len(client.scheduler_info().get("workers", {})))
        return client, None, f"dask {scheduler} ({n} workers)", n
    n = positive_int("--workers", workers)
    cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                       dashboard_address=None)
    return distributed.Client(cluster), cluster, f"local dask cluster ({n} workers)", n


def run_study(study: Study, out: str | Path, workers: int | None = None,
              scheduler: str | None = None, fresh: bool = False,
              progress: bool = True, stream: TextIO | None = None,
              stop_after: int | None = None, batch: bool = True) -> SweepResult:
    """Compute every point the folder ``out`` lacks and write the folder.

    Args:
        workers: run on a local Dask cluster of this many worker processes.
        scheduler: run on the Dask cluster at ``tcp://HOST:PORT``.
        fresh: drop the rows already in ``out``.
        progress: report progress on ``stream`` (default stderr).
        stop_after: stop after this many new points (the table and figures are then those of
            the points so far, ``complete`` False) — a resumable stop, as an interrupt is.
        batch: simulate the points of a chunk that share a plan together by MuJoCo's threaded
            rollout (:mod:`twinrig.study.batch`; measured faster, ``bench/bench_sweep.py``);
            False: each point alone through :func:`twinrig.pipeline.play`.
    """
    if workers is not None and scheduler is not None:
        raise ParameterError("give --workers or --scheduler, not both")
    t0 = time.perf_counter()
    folder = StudyFolder(study, out, fresh=fresh)
    rows = folder.done()
    reused = len(rows)
    points = study.points()
    todo: Items = [(i, p) for i, p in enumerate(points) if i not in rows]
    if stop_after is not None:
        todo = todo[:max(0, int(stop_after))]
    folder.write_study_json(complete=False)
    prog = SweepProgress(len(points), reused, stream) if progress else None
    computed = 0

    def emit(new: list[dict[str, Any]]) -> None:
        nonlocal computed
        folder.append(new)
        for r in new:
            rows[int(r["point"])] = r
        computed += len(new)
        if prog is not None:
            prog.update(len(new))

    executor = "in-process"
    interrupted = False
    try:
        if todo and (workers is not None or scheduler is not None):
            client, cluster, executor, n = _connect(workers, scheduler)
            try:
                _on_dask(study, todo, emit, client, n, batch)
            finally:
                client.close()
                if cluster is not None:
                    cluster.close()
        elif todo:
            _in_process(study, todo, emit, batch)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        folder.close()
        if prog is not None:
            prog.close()
    wall = time.perf_counter() - t0
    complete = len(rows) == len(points)
    folder.write_study_json(complete, {"executor": executor, "batched": batch,
                                       "computed": computed,
                                       "reused": reused, "wall_time": wall,
                                       "interrupted": interrupted})
    if rows:
        folder.write_table(rows)
    if interrupted:
        raise KeyboardInterrupt
    return SweepResult(folder.path, rows, computed, reused, wall, complete, executor)


def tables_equal(a: Mapping[int, Mapping[str, Any]], b: Mapping[int, Mapping[str, Any]],
                 cols: Sequence[str]) -> bool:
    """Whether two studies' rows are the same, bit for bit (NaN equal to NaN)."""
    if set(a) != set(b):
        return False
    for i in a:
        for c in cols:
            x, y = a[i].get(c), b[i].get(c)
            if isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y):
                continue
            if x != y:
                return False
    return True
