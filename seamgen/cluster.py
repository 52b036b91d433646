"""Plain function calls fanned out as Ray tasks: what `seamgen regress --ray ADDRESS` runs
its cells on (docs/cluster.md). Ray is the optional extra `seamgen[cluster]`; nothing else
of seamgen imports it.

`fan_out(fn, items, address)` returns `[fn(item) for item in items]`, in item order, with
every call one Ray task (one CPU each). `fn` and the items travel by pickle: `fn` must be
importable on every node (a module-level function, or a functools.partial of one) and
return plain data. A task whose worker process dies (killed, out of memory, a lost node)
is run again, up to `max_retries` times; an exception raised by `fn` is not retried (it
would only repeat) and is raised here as it was raised there.

address: "local" starts a Ray on this machine with one worker per core (bound to
127.0.0.1, shut down again at the end) or uses the one this process already runs;
"auto" joins the cluster that `ray start` runs on this machine; "HOST:PORT" joins the
cluster whose head listens there (`ray start --head --port=PORT`)."""

from __future__ import annotations

import os
import socket
from contextlib import contextmanager
from typing import Callable, Iterable, TypeVar

from seamgen.errors import SeamgenError

LOCAL = "local"
MAX_RETRIES = 3  # a killed task is run again this many times before the run fails
PROBE_TIMEOUT_S = 5.0  # Ray itself waits minutes for a head that is not there

T = TypeVar("T")
R = TypeVar("R")


class ClusterError(SeamgenError):
    """Ray is not installed, the cluster cannot be reached, or its tasks keep dying (exit 2)."""

    def __init__(self, message: str):
        super().__init__(message, "--ray")


def _import_ray():
    try:
        import ray
    except ImportError:
        raise ClusterError("Ray is not installed: pip install 'seamgen[cluster]' (or 'ray>=2.9,<3')") from None
    return ray


def _one_line(e: BaseException) -> str:
    text = " ".join(str(e).split())
    return text if len(text) <= 300 else text[:297] + "..."


def _probe(address: str) -> None:
    """A quick TCP connect to HOST:PORT, so that a wrong address fails in seconds."""
    host, sep, port = address.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise ClusterError(f"{address!r} is not an address: give HOST:PORT of the Ray head (ray start --head "
                           "--port=6379), 'auto' for the cluster running on this machine, or 'local'")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=PROBE_TIMEOUT_S).close()
    except OSError as e:
        raise ClusterError(f"cannot reach the Ray head at {address} ({e.strerror or e}); start it with "
                           f"`ray start --head --port={port}` or use --ray local") from None


def connect(address: str) -> bool:
    """Attach this process to Ray at `address`; True when it started or joined a Ray that
    the caller must shut down again, False when this process was attached already (that
    Ray is used as it is, e.g. a test's local Ray)."""
    ray = _import_ray()
    if ray.is_initialized():
        return False
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # no usage reports leave this machine
    quiet = {"include_dashboard": False, "logging_level": "error", "log_to_driver": False}
    if address == LOCAL:
        try:
            ray.init(num_cpus=os.cpu_count() or 1, _node_ip_address="127.0.0.1", **quiet)
        except Exception as e:
            raise ClusterError(f"cannot start a local Ray: {_one_line(e)}") from None
        return True
    if address != "auto":
        _probe(address)
    try:
        ray.init(address=address, **{k: v for k, v in quiet.items() if k != "include_dashboard"})
    except Exception as e:
        raise ClusterError(f"cannot join the Ray cluster at {address}: {_one_line(e)}") from None
    return True


@contextmanager
def session(address: str):
    """Ray at `address` for the body of the with-block (see connect); a Ray it started or
    joined is shut down (left) at the end."""
    owned = connect(address)
    try:
        yield _import_ray()
    finally:
        if owned:
            _import_ray().shutdown()


def _call(fn, item):
    return fn(item)


def fan_out(fn: Callable[[T], R], items: Iterable[T], address: str, max_retries: int = MAX_RETRIES) -> list[R]:
    """[fn(item) for item in items], each call a Ray task at `address` (see the module doc)."""
    items = list(items)
    with session(address) as ray:
        task = ray.remote(num_cpus=1, max_retries=max_retries, retry_exceptions=False)(_call)
        refs = [task.remote(fn, item) for item in items]
        try:
            return ray.get(refs)
        except ray.exceptions.RayTaskError as e:  # fn raised: the same exception here
            _cancel_pending(ray, refs)
            cause = e.cause if isinstance(e.cause, BaseException) else None
            if cause is None:
                raise
            raise cause from None
        except ray.exceptions.RayError as e:  # workers or nodes died more often than max_retries
            _cancel_pending(ray, refs)
            raise ClusterError(f"a task failed {max_retries + 1} times ({type(e).__name__}): "
                               f"{_one_line(e)}") from None


def _cancel_pending(ray, refs) -> None:
    """Cancel the tasks that have not finished. Only those: cancelling a task that already
    finished or failed can abort the driver inside Ray ("Check failed: ... Tried to complete
    task that was not pending", seen on CI after a task raised)."""
    _, pending = ray.wait(refs, num_returns=len(refs), timeout=0)
    for r in pending:
        ray.cancel(r)
