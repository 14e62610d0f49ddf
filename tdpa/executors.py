"""Where a sweep's runs execute, behind one small interface: this machine's processes (``local``, the default) or
an existing Dask cluster (``dask``, the ``[cluster]`` extra; docs/SWEEPS.md). Each yields a task's result as it
finishes, in whatever order; the sweep sorts its rows, so they do not depend on the executor."""

from __future__ import annotations

import importlib
import uuid
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from typing import Any, Callable, Iterator, Protocol, Sequence

from common.errors import ConfigError, EnvironmentFailure

CONNECT_TIMEOUT_S = 10.0  # how long a Dask client waits for its scheduler
PROJECT_MODULE = "tdpa.sweep"  # what each Dask worker must import to run a sweep's task


class Executor(Protocol):
    """Runs ``fn(*args)`` for each tuple of ``tasks``, yielding (the task's index, its result) as each finishes."""

    def map(self, fn: Callable[..., Any], tasks: Sequence[tuple]) -> Iterator[tuple[int, Any]]: ...

    def describe(self) -> str: ...


@dataclass(frozen=True)
class LocalExecutor:
    """``jobs`` processes of this machine (1: in this process, in order)."""

    jobs: int

    def map(self, fn: Callable[..., Any], tasks: Sequence[tuple]) -> Iterator[tuple[int, Any]]:
        if self.jobs <= 1:
            for i, args in enumerate(tasks):
                yield i, fn(*args)
            return
        with ProcessPoolExecutor(max_workers=self.jobs) as pool:
            futures = {pool.submit(fn, *args): i for i, args in enumerate(tasks)}
            for fut in as_completed(futures):
                yield futures[fut], fut.result()

    def describe(self) -> str:
        return f"on {self.jobs} process{'es' if self.jobs != 1 else ''}"


@dataclass(frozen=True)
class DaskExecutor:
    """The Dask scheduler at ``scheduler`` (e.g. ``tcp://10.0.0.5:8786``) and its workers, each with this project
    installed. Tasks go out as they are; results come back as each finishes."""

    scheduler: str

    def _client(self):
        try:
            from distributed import Client
        except ImportError:
            raise EnvironmentFailure("--executor dask needs Dask's distributed: "
                                     "pip install 'tdpa-cloud[cluster]'") from None
        try:
            return Client(self.scheduler, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
        except (OSError, TimeoutError, ValueError) as exc:
            raise EnvironmentFailure(f"cannot reach the Dask scheduler at {self.scheduler}: "
                                     f"{' '.join(str(exc).split()) or type(exc).__name__}") from None

    def map(self, fn: Callable[..., Any], tasks: Sequence[tuple]) -> Iterator[tuple[int, Any]]:
        from distributed import as_completed as completed

        batch = uuid.uuid4().hex  # keys unique on a scheduler that other sweeps share
        with self._client() as client:
            check_workers(client, PROJECT_MODULE)
            futures = {client.submit(fn, *args, pure=False, key=f"tdpa-run-{batch}-{i}"): i
                       for i, args in enumerate(tasks)}
            for fut in completed(futures, loop=client.loop):
                yield futures[fut], fut.result()

    def describe(self) -> str:
        return f"on the Dask cluster at {self.scheduler}"


def check_workers(client, module: str) -> None:
    """An EnvironmentFailure naming every worker of ``client``'s cluster that cannot import ``module`` (the project
    is not installed there), or none at all. ``importlib.import_module`` travels by name, so the check itself needs
    nothing of the project on the workers."""
    answers = client.run(importlib.import_module, module, on_error="return")
    if not answers:
        raise EnvironmentFailure(f"the Dask cluster at {client.scheduler.address} has no workers")
    missing = sorted(w for w, got in answers.items() if isinstance(got, BaseException))
    if missing:
        why = answers[missing[0]]
        raise EnvironmentFailure(f"{len(missing)} of {len(answers)} Dask workers cannot import {module} (is tdpa-cloud "
                                 f"installed there?): {', '.join(missing)}: {type(why).__name__}: {why}")


EXECUTORS = ("local", "dask")


def executor(name: str, *, jobs: int, scheduler: str | None) -> Executor:
    """The executor ``name`` (one of :data:`EXECUTORS`); a ConfigError in one line for a bad combination."""
    if name == "local":
        if scheduler:
            raise ConfigError("--scheduler is a Dask scheduler's address: give it with --executor dask")
        return LocalExecutor(jobs)
    if name == "dask":
        if not scheduler:
            raise ConfigError("--executor dask needs --scheduler ADDRESS, e.g. tcp://127.0.0.1:8786 "
                              "(docs/SWEEPS.md)")
        return DaskExecutor(scheduler)
    raise ConfigError(f"executor '{name}' is not one of {', '.join(EXECUTORS)}")
