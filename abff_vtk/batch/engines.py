"""Engines that run a batch's chunks: a local process pool, the calling process, a Dask cluster.

Also the checks of the engine options (``workers``, ``scheduler``,
``dask_timeout``) and the probe of a Dask scheduler's address, so that nothing
waits without a bound.
"""

from __future__ import annotations

import asyncio
import concurrent.futures as cf
import logging
import multiprocessing
import os
import socket
import threading
import urllib.parse
import uuid
from collections.abc import Mapping
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from ..errors import InputError
from .results import BatchOptionError, _message
from .worker import _run_chunk, _worker_init

__all__ = [
    "DEFAULT_DASK_TIMEOUT",
]

logger = logging.getLogger(__name__)


#: Seconds to wait for a Dask scheduler to answer, and for its first worker.
DEFAULT_DASK_TIMEOUT = 10.0


class _PoolEngine:
    """A local process pool; a dead worker breaks it, so it is recreated."""

    breaks_all = True

    def __init__(self, workers: int, mp_context: Any) -> None:
        if isinstance(mp_context, str) or mp_context is None:
            mp_context = multiprocessing.get_context(mp_context or "spawn")
        self.context = mp_context
        self.capacity = workers
        self.description = f"process pool ({workers} worker{'s' if workers != 1 else ''})"
        self.restarts = 0
        self.pool = self._new()

    def _new(self) -> cf.ProcessPoolExecutor:
        return cf.ProcessPoolExecutor(
            self.capacity,
            mp_context=self.context,
            initializer=_worker_init,
            initargs=(os.getpid(),),
        )

    def submit(self, tasks, job):
        try:
            return self.pool.submit(_run_chunk, tasks, job)
        except BrokenProcessPool as exc:  # broke since the last wait
            future: cf.Future = cf.Future()
            future.set_exception(exc)
            return future

    def wait(self, futures):
        return cf.wait(futures, timeout=1.0, return_when=cf.FIRST_COMPLETED)[0]

    def wait_all(self, futures) -> None:
        cf.wait(futures)

    def outcome(self, future) -> tuple[str, Any]:
        exc = future.exception()
        if exc is None:
            return "ok", future.result()
        if isinstance(exc, BrokenProcessPool):
            return "died", str(exc)
        return "error", _message(exc)

    def recover(self) -> None:
        self.pool.shutdown(wait=False, cancel_futures=True)
        self.pool = self._new()
        self.restarts += 1
        logger.warning("a worker process died; the process pool was recreated")

    def close(self, cancel: bool = False) -> None:
        self.pool.shutdown(wait=not cancel, cancel_futures=cancel)


class _SerialEngine:
    """The calling process, one chunk after the other."""

    breaks_all = False
    restarts = 0
    capacity = 1
    description = "the calling process (serial)"

    def submit(self, tasks, job):
        future: cf.Future = cf.Future()
        try:
            future.set_result(_run_chunk(tasks, job))
        except Exception as exc:  # noqa: BLE001
            future.set_exception(exc)
        return future

    def wait(self, futures):
        return set(futures)

    def wait_all(self, futures) -> None:
        pass

    def outcome(self, future):
        exc = future.exception()
        return ("ok", future.result()) if exc is None else ("error", _message(exc))

    def recover(self) -> None:
        pass

    def close(self, cancel: bool = False) -> None:
        pass


class _DaskEngine:
    """A Dask distributed cluster: an existing Client, an address, or a LocalCluster.

    Nothing here waits without a bound: an address is probed first (a TCP
    connection, then Dask's handshake and an ``identity`` request, all within
    ``timeout`` seconds), and a cluster without workers is given ``timeout``
    seconds for the first one to join.
    """

    breaks_all = False
    restarts = 0

    def __init__(self, scheduler: Any, workers: int | None, timeout: float) -> None:
        try:
            import distributed
        except ImportError:
            raise InputError(
                "the Dask engine needs dask.distributed: pip install 'abff-vtk[batch]'"
            ) from None
        self.distributed = distributed
        self.owned: list[Any] = []
        if isinstance(scheduler, distributed.Client):
            self.client = scheduler
            where = f"Dask client {scheduler.scheduler.address}"
            address = scheduler.scheduler.address
        elif scheduler == "local-dask":
            cluster = distributed.LocalCluster(
                n_workers=workers or _cpu_count(),
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                silence_logs=logging.ERROR,
            )
            self.owned.append(cluster)
            self.client = distributed.Client(cluster)
            self.owned.insert(0, self.client)
            where = address = "Dask LocalCluster"
            timeout = max(timeout, 60.0)  # its worker processes are starting
        elif not isinstance(scheduler, str):
            raise BatchOptionError(
                "scheduler must be None, 'local-dask', 'serial', a Dask address or a "
                f"dask.distributed.Client; got {type(scheduler).__name__}"
            )
        else:
            address = scheduler
            security = _dask_security(distributed, address)
            _probe(address, timeout, security)
            try:
                self.client = distributed.Client(address, timeout=f"{timeout}s", security=security)
            except (OSError, TimeoutError, ValueError) as exc:
                raise InputError(
                    f"cannot connect to the Dask scheduler {address!r}: {exc}"
                ) from exc
            self.owned.append(self.client)
            where = f"Dask cluster {address}"
        try:
            threads = sum(self.client.nthreads().values())
            if threads == 0:
                try:
                    self.client.wait_for_workers(1, timeout=timeout)
                except (TimeoutError, asyncio.TimeoutError):
                    raise InputError(
                        f"the Dask scheduler {address!r} has no workers: none joined within "
                        f"{timeout:g} s; start some with `dask worker {address}`, or wait "
                        "longer with --dask-timeout"
                    ) from None
                threads = sum(self.client.nthreads().values())
        except BaseException:
            self.close()
            raise
        self.capacity = max(1, threads)
        self.description = f"{where} ({self.capacity} worker thread{'s' if threads != 1 else ''})"
        try:
            from distributed.scheduler import KilledWorker
        except ImportError:  # pragma: no cover - moved in some versions
            KilledWorker = type("KilledWorker", (Exception,), {})  # noqa: N806
        self.killed = KilledWorker
        self.run = uuid.uuid4().hex[:12]
        self.counter = 0

    def submit(self, tasks, job):
        self.counter += 1
        key = f"abff-batch-{self.run}-{self.counter}"
        return self.client.submit(_run_chunk, list(tasks), job, pure=False, key=key)

    def wait(self, futures):
        try:
            return self.distributed.wait(futures, timeout=1.0, return_when="FIRST_COMPLETED").done
        except TimeoutError:
            return set()

    def wait_all(self, futures) -> None:
        self.distributed.wait(futures)

    def outcome(self, future):
        status = future.status
        if status == "finished":
            value = future.result()
            future.release()
            return "ok", value
        if status == "cancelled":
            return "error", "the Dask task was cancelled (scheduler or workers lost)"
        exc = future.exception()
        future.release()
        if isinstance(exc, self.killed):
            return "died", str(exc)
        return "error", _message(exc)

    def recover(self) -> None:
        pass

    def close(self, cancel: bool = False) -> None:
        for thing in self.owned:
            try:
                thing.close()
            except Exception:  # noqa: BLE001 - closing is best effort
                logger.debug("closing %r failed", thing, exc_info=True)


#: Address schemes of Dask schedulers that ``scheduler=`` accepts as a string.
_DASK_SCHEMES = ("tcp", "tls", "inproc")


def _dask_address(address: str) -> str:
    """Check the form of a scheduler address (a usage error when it is wrong)."""
    parts = urllib.parse.urlsplit(address)
    if parts.scheme not in _DASK_SCHEMES:
        raise BatchOptionError(
            f"the Dask scheduler address must be tcp://HOST:PORT (or tls://HOST:PORT with "
            f"certificates in Dask's configuration), got {address!r}"
        )
    if parts.scheme != "inproc":
        try:
            port = parts.port
        except ValueError:
            port = -1
        if not parts.hostname or port == -1 or parts.path not in ("", "/"):
            raise BatchOptionError(
                f"the Dask scheduler address must be {parts.scheme}://HOST:PORT, got {address!r}"
            )
    return address


def _dask_security(distributed: Any, address: str) -> Any:
    """The TLS settings for a ``tls://`` address (from Dask's configuration), else None."""
    if not address.startswith("tls://"):
        return None
    security = distributed.Security()
    if not (security.tls_ca_file and (security.tls_client_cert or security.tls_cert)):
        raise BatchOptionError(
            f"the Dask scheduler {address!r} uses TLS, which needs certificates that "
            "`abff-vtk batch` does not take as options: set distributed.comm.tls.ca-file and "
            "distributed.comm.tls.client.cert/key in Dask's configuration (or the "
            "DASK_DISTRIBUTED__COMM__TLS__* variables), or, in Python, pass "
            "run_batch(scheduler=distributed.Client(address, security=...))"
        )
    return security


def _probe(address: str, timeout: float = DEFAULT_DASK_TIMEOUT, security: Any = None) -> None:
    """Fail fast, with a clear message, unless a Dask scheduler answers at ``address``.

    A TCP connection first (nothing listening is refused at once), then Dask's
    handshake and an ``identity`` request, within ``timeout`` seconds: a
    listener that never answers, or that speaks another protocol, or a Dask
    worker's address, is an error instead of a hang.
    """
    parts = urllib.parse.urlsplit(address)
    if parts.scheme in ("tcp", "tls") and parts.hostname is not None:
        try:
            port = parts.port or 8786
            socket.create_connection((parts.hostname, port), timeout=min(5.0, timeout)).close()
        except (OSError, ValueError) as exc:
            raise InputError(
                f"cannot connect to the Dask scheduler {address!r}: {exc}; start one with "
                "`dask scheduler` (and workers with `dask worker ADDRESS`), or use "
                "--scheduler local-dask"
            ) from exc
    import distributed.comm

    async def ask() -> Any:
        kwargs = security.get_connection_args("client") if security is not None else {}
        comm = await distributed.comm.connect(address, timeout=timeout, **kwargs)
        try:
            await comm.write({"op": "identity", "reply": True})
            return await comm.read()
        finally:
            comm.abort()

    box: dict[str, Any] = {}

    def run() -> None:  # a thread of its own: the caller may be inside an event loop
        try:
            box["answer"] = asyncio.run(asyncio.wait_for(ask(), timeout))
        except BaseException as exc:  # noqa: BLE001 - reported below
            box["error"] = exc

    thread = threading.Thread(target=run, name="abff-batch-dask-probe", daemon=True)
    thread.start()
    thread.join(timeout + 5.0)
    answer, error = box.get("answer"), box.get("error")
    if thread.is_alive() or isinstance(error, (TimeoutError, asyncio.TimeoutError)):
        raise InputError(
            f"something listens at {address!r}, but it did not answer as a Dask scheduler "
            f"within {timeout:g} s: check the address (a scheduler's port is 8786 by "
            "default), or wait longer with --dask-timeout"
        )
    if error is not None:
        why = (
            "it closed the connection"
            if isinstance(error, OSError)
            else "it speaks another protocol"
        )
        raise InputError(
            f"{address!r} does not answer as a Dask scheduler ({why}): check the address "
            "(a scheduler's port is 8786 by default)"
        )
    kind = answer.get("type") if isinstance(answer, Mapping) else None
    if kind != "Scheduler":
        what = (
            f"a Dask {kind.lower()}, not a scheduler"
            if isinstance(kind, str)
            else ("not a Dask scheduler")
        )
        raise InputError(
            f"{address!r} is {what}: pass the scheduler's address (`dask scheduler` prints it)"
        )


def _cpu_count() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)


def _check_engine(scheduler: Any, workers: Any, timeout: Any) -> None:
    """Check the engine options before any work (usage errors)."""
    if workers is not None and (
        isinstance(workers, bool) or not isinstance(workers, int) or workers < 1
    ):
        raise BatchOptionError(f"workers must be a positive integer, got {workers!r}")
    if (
        isinstance(timeout, bool)
        or not isinstance(timeout, (int, float))
        or not (0 < timeout < 1e6)
    ):
        raise BatchOptionError(
            f"dask_timeout must be a positive number of seconds, got {timeout!r}"
        )
    if scheduler is None or (isinstance(scheduler, str) and scheduler in ("serial", "local-dask")):
        return
    if not isinstance(scheduler, str):
        if not (hasattr(scheduler, "submit") and hasattr(scheduler, "scheduler")):
            raise BatchOptionError(
                "scheduler must be None, 'local-dask', 'serial', a Dask address or a "
                f"dask.distributed.Client; got {type(scheduler).__name__}"
            )
    else:
        if "://" not in scheduler:
            raise BatchOptionError(
                "scheduler must be 'local-dask', 'serial', a Dask address such as "
                f"tcp://HOST:8786, or a dask.distributed.Client; got {scheduler!r}"
            )
        _dask_address(scheduler)


def _make_engine(
    scheduler: Any, workers: int | None, mp_context: Any, timeout: float = DEFAULT_DASK_TIMEOUT
):
    _check_engine(scheduler, workers, timeout)
    if scheduler is None:
        return _PoolEngine(workers or _cpu_count(), mp_context)
    if isinstance(scheduler, str) and scheduler == "serial":
        return _SerialEngine()
    return _DaskEngine(scheduler, workers, float(timeout))
