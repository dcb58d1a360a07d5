"""Many runs at once on Dask: an embedded local cluster by default, or an existing scheduler.

`Workers` starts a `distributed.LocalCluster` with one single-threaded worker process per core (and
stops it on exit), or connects to `tcp://HOST:PORT`. Each worker imports the master once and keeps
each FMU it meets unpacked (`ExtractedFmu`) for all its later runs. Tasks are plain module-level
functions, so any Dask cluster (local, SSH, SLURM through dask-jobqueue) runs them unchanged.

A task never raises for a failed run: `run_row` returns the run's summary flattened into one row with
`complete` and `error` (the cause), so a diverged run is a row of the table, not a crashed sweep.
"""
from __future__ import annotations

import logging
import os
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

from cosim.core.fmu import ExtractedFmu
from cosim.core.scenario import Scenario

# -- worker side -----------------------------------------------------------------------------------------
_EXTRACTED: dict[str, ExtractedFmu] = {}   # per worker process: FMU path -> unpacked once


def extracted_fmu(fmu_path: Path) -> ExtractedFmu:
    """The FMU unpacked once per process (again if the archive was rebuilt since)."""
    key = str(fmu_path)
    files = _EXTRACTED.get(key)
    if files is None or not files.is_current():
        if files is not None:
            files.remove()
        files = _EXTRACTED[key] = ExtractedFmu.of(fmu_path)
    return files


def _remove_extracted() -> None:
    for files in _EXTRACTED.values():
        files.remove()
    _EXTRACTED.clear()


def warm_up() -> int:
    """Import what a run needs (pybullet, the plant, fmpy) and load the rating's compiled code, so that no task
    pays for either (numba's on-disk cache makes the load fast after the first compilation on a machine)."""
    import atexit

    import plant  # noqa: F401
    from cosim.core import lockstep  # noqa: F401
    from cosim.rating import iso18571
    iso18571.warm_up()
    if not _WARM:
        atexit.register(_remove_extracted)
        _WARM.append(os.getpid())
    return os.getpid()


_WARM: list[int] = []


def _warm_worker_plugin() -> Any:
    """A Dask worker plugin that warms every worker up, also those that join the cluster later (SLURM jobs)."""
    from distributed.diagnostics.plugin import WorkerPlugin

    class WarmWorker(WorkerPlugin):
        name = "cosim-warm-up"

        def setup(self, worker: Any) -> None:
            warm_up()

        def teardown(self, worker: Any) -> None:
            _remove_extracted()

    return WarmWorker()


def flatten(data: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested summary -> one level with dotted keys; only scalars are kept."""
    flat: dict[str, Any] = {}
    for key, value in data.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(flatten(value, name + "."))
        elif value is None or isinstance(value, (bool, int, float, str)):
            flat[name] = value
    return flat


def run_scenario(scenario: Scenario):  # noqa: ANN201 - master.Result
    """One run on this worker with its FMU unpacked once; never raises for a failure inside the run."""
    from cosim.core.lockstep import run
    return run(scenario, quiet=True, extracted=extracted_fmu(scenario.fmu_path))


def run_row(scenario: Scenario, tags: dict[str, Any] | None = None) -> dict[str, Any]:
    """One run reduced to a row: `tags` (e.g. the swept values), the summary's scalars, `complete`, `error`."""
    start, cpu_start = time.perf_counter(), time.process_time()
    row: dict[str, Any] = dict(tags or {})
    try:
        summary = run_scenario(scenario).summary
        row.update(flatten({k: v for k, v in summary.items() if k not in ("fmu_parameters", "fmu")}))
    except Exception as exc:  # an error before the run starts (bad FMU parameter...) is a row too
        row.update(complete=False, error=f"{type(exc).__name__}: {exc}")
    row["task_wall_s"] = time.perf_counter() - start
    row["task_cpu_s"] = time.process_time() - cpu_start   # below the wall time: the worker waited for a core
    row["worker_pid"] = os.getpid()
    return row


# -- client side -----------------------------------------------------------------------------------------
class Workers:
    """A Dask client on an embedded local cluster (default) or on an existing scheduler.

    Use as a context manager; the embedded cluster is stopped on exit, an existing one is left running.
    """

    def __init__(self, scheduler: str | None = None, n_workers: int | None = None) -> None:
        self.scheduler = scheduler
        self.requested = n_workers
        self.client: Any = None
        self._cluster: Any = None
        self.startup_s = 0.0

    def __enter__(self) -> "Workers":
        import dask
        from distributed import Client, LocalCluster
        start = time.perf_counter()
        if self.scheduler:
            self.client = Client(self.scheduler, timeout="30s")
            if self.requested:
                self.client.wait_for_workers(self.requested, timeout=120)
        else:
            import warnings
            # the scheduler's HTTP endpoint falls back to a free port when 8787 is taken (another cluster): fine
            warnings.filterwarnings("ignore", message="Port .* is already in use", category=UserWarning)
            n = self.requested or os.cpu_count() or 1
            # one single-threaded process per core: pybullet and the FMU hold the GIL
            # the workers' statistical profiler samples every thread's stack 100 times a second: no use here
            with dask.config.set({"distributed.worker.profile.enabled": False}):
                self._cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                                             dashboard_address=None, silence_logs=logging.ERROR,
                                             worker_dashboard_address=None)
            self.client = Client(self._cluster)
            self.client.wait_for_workers(n, timeout=120)
        self.client.register_plugin(_warm_worker_plugin(), name="cosim-warm-up")
        self.startup_s = time.perf_counter() - start
        return self

    def __exit__(self, *exc: object) -> None:
        if self.client is not None:
            self.client.close()
        if self._cluster is not None:
            self._cluster.close()

    @property
    def n_workers(self) -> int:
        return len(self.client.scheduler_info(n_workers=-1)["workers"])

    def map(self, function: Callable[..., Any], items: Sequence[Any], *args: Any,
            on_result: Callable[[int, Any], None] | None = None,
            on_error: Callable[[Any, BaseException], Any] | None = None, **kwargs: Any) -> list[Any]:
        """function(item, *args, **kwargs) for every item, results in item order.

        `on_result(index, result)` is called as each finishes (progress). A task whose worker died
        gives `on_error(item, exception)` instead (default: re-raise).
        """
        from distributed import as_completed
        futures = [self.client.submit(function, item, *args, pure=False, **kwargs) for item in items]
        index = {f.key: i for i, f in enumerate(futures)}
        results: list[Any] = [None] * len(futures)
        try:
            for future in as_completed(futures):
                i = index[future.key]
                try:
                    results[i] = future.result()
                except Exception as exc:
                    if on_error is None:
                        raise
                    results[i] = on_error(items[i], exc)
                if on_result is not None:
                    on_result(i, results[i])
        except BaseException:
            self.client.cancel(futures)
            raise
        return results


def run_all(scenarios: Iterable[Scenario], workers: Workers | None = None, scheduler: str | None = None,
            n_workers: int | None = None) -> list[Any]:
    """Every scenario's `master.Result`, in order, on `workers` or on a cluster started for the call."""
    scenarios = list(scenarios)
    if workers is not None:
        return workers.map(run_scenario, scenarios)
    with Workers(scheduler, n_workers) as own:
        return own.map(run_scenario, scenarios)
