"""Grids on a Ray cluster: every run of a grid is one Ray task, its folder shipped back here.

A task runs on a worker exactly what the local backend runs here (``scheduler._Job``: the
remaining ``train --transport inproc`` and evaluation commands of the run), in a scratch
folder of that worker, and returns the run folder as a tar archive, which this machine
unpacks at ``<root>/<grid>/<run>``. Head and workers share no disk that way; a cluster that
does share one names the path at which its workers see ``--root`` (``shared_root``), and the
runs are written there directly.

A run this machine holds part of (an interrupted grid) goes to its worker as an archive and
resumes from its checkpoint. A task whose worker dies leaves its scratch folder on that
node: the retry ``run_grid`` makes resumes from it when Ray places it there again, else from
what this machine holds. The paths a run writes into its files (``summary.json``,
``config.yaml``, the evaluations) are rewritten to the folder it ends up in, so a run trained
on a worker reads exactly as one trained here.
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import io
import json
import os
import shutil
import socket
import sys
import tarfile
import tempfile
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import ray
import ray.exceptions

from pccl_agent.research.grids import RunSpec
from pccl_agent.research.scheduler import RunOutcome, _Job, drop_resume_replay
from pccl_agent.training.run_lock import LOCK_NAME

REWRITTEN_FILES = ("summary.json", "config.yaml", "eval_kinematic.json",
                   "eval_real_standin.json")
"""The files of a run that name its folder (a run's other files name none, or are logs)."""
SCRATCH = "pccl-ray"
"""The workers' scratch folder for runs, under their temp dir (or the scratch given)."""


class ClusterError(RuntimeError):
    """No Ray cluster could be reached or started; the message says which and why."""


def connect(address: str | None, num_cpus: int, runtime_env: dict[str, Any] | None = None,
            probe_s: float = 5.0) -> str:
    """Join the cluster at ``address``, or start a local Ray with ``num_cpus`` CPUs; return
    a line saying which. A head that does not answer within ``probe_s`` is a ClusterError,
    not a minute of Ray's own reconnecting."""
    if ray.is_initialized():
        return f"Ray already running here ({_cpus()} CPUs)"
    options: dict[str, Any] = {"runtime_env": runtime_env, "logging_level": "warning",
                               "log_to_driver": False}
    if address is None:
        ray.init(num_cpus=num_cpus, include_dashboard=False, **options)
        return f"a local Ray with {_cpus()} CPUs"
    if address != "auto":
        host, _, port = address.removeprefix("ray://").rpartition(":")
        try:
            socket.create_connection((host.strip("[]"), int(port)), timeout=probe_s).close()
        except OSError as exc:
            raise ClusterError(f"no Ray cluster answers at {address} ({exc.strerror or exc}); "
                               f"start one with `ray start --head --port {port}`") from exc
    try:
        ray.init(address=address, **options)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        hint = "" if os.environ.get("RAY_AUTH_MODE") else \
            " (a head with token authentication, Ray's default, also needs RAY_AUTH_MODE=token " \
            "and its ~/.ray/auth_token here: docs/cluster.md)"
        raise ClusterError(f"cannot join the Ray cluster at {address}: "
                           f"{' '.join(str(exc).split())[:300]}{hint}") from exc
    return f"the Ray cluster at {address} ({_cpus()} CPUs)"


def disconnect() -> None:
    """Leave the cluster (and end a local Ray this process started)."""
    ray.shutdown()


def _cpus() -> int:
    """The CPUs the cluster has now (workers that join later add theirs)."""
    return int(ray.cluster_resources().get("CPU", 0))


def _die_with_parent() -> None:
    """In a run's child process: be killed when the Ray worker that started it dies, so a
    cancelled or crashed task leaves no training behind (Linux ``PR_SET_PDEATHSIG``)."""
    if sys.platform.startswith("linux"):
        ctypes.CDLL(None, use_errno=True).prctl(1, 9)  # PR_SET_PDEATHSIG, SIGKILL


def pack(run_dir: Path) -> bytes:
    """``run_dir`` as an uncompressed tar archive (checkpoints hardly compress), its lock
    left out."""
    buffer = io.BytesIO()
    with tarfile.open(fileobj=buffer, mode="w") as tar:
        tar.add(run_dir, arcname=".", filter=lambda t: None if Path(t.name).name == LOCK_NAME
                else t)
    return buffer.getvalue()


def unpack(data: bytes, run_dir: Path) -> None:
    """Replace ``run_dir`` by the folder archived in ``data``: unpacked beside it first, so an
    interrupted unpack leaves the old folder as it was."""
    incoming = run_dir.with_name(f".{run_dir.name}.incoming-{os.getpid()}")
    shutil.rmtree(incoming, ignore_errors=True)
    incoming.mkdir(parents=True)
    with tarfile.open(fileobj=io.BytesIO(data), mode="r") as tar:
        tar.extractall(incoming, filter="data")
    shutil.rmtree(run_dir, ignore_errors=True)
    incoming.rename(run_dir)


def rewrite_paths(run_dir: Path, written_as: str, final: str) -> None:
    """Make the run's files name ``final``, the folder it lives in now, where the worker
    that trained it wrote ``written_as``."""
    if written_as == final:
        return
    for name in REWRITTEN_FILES:
        path = run_dir / name
        if not path.exists():
            continue
        old, new = written_as, final
        if name.endswith(".json"):  # as JSON spells them
            old, new = json.dumps(old)[1:-1], json.dumps(new)[1:-1]
        path.write_text(path.read_text().replace(old, new))


def _epochs_in(run_dir: Path) -> int:
    """Epochs the checkpoint in ``run_dir`` has done; -1 without one (or unreadable)."""
    if (run_dir / "summary.json").exists():
        return sys.maxsize
    if not (run_dir / "checkpoint.pt").exists():
        return -1
    from pccl_agent.training.checkpoint import CheckpointError, load_checkpoint

    try:
        return int(load_checkpoint(run_dir / "checkpoint.pt")["epoch"])
    except (CheckpointError, KeyError, OSError):
        return -1


def _stage(run_dir: Path, payload: bytes | None) -> None:
    """Lay the run's folder out on this worker: what the head holds of it, unless an earlier
    attempt that died on this node got further."""
    if payload is None:
        return
    arrived = run_dir.with_name(f".{run_dir.name}.arrived")
    unpack(payload, arrived)
    if _epochs_in(arrived) >= _epochs_in(run_dir):
        shutil.rmtree(run_dir, ignore_errors=True)
        arrived.rename(run_dir)
    else:
        shutil.rmtree(arrived)


def attempt(spec_fields: dict[str, Any], key: str, eval_episodes: int,
            payload: bytes | None, scratch: str | None, shared_dir: str | None
            ) -> dict[str, Any]:
    """One attempt at a run, on the worker Ray placed it on (the body of the Ray task).

    Args:
        spec_fields: The ``RunSpec``'s fields.
        key: Names the grid's scratch folder on the workers (the head and its root).
        eval_episodes: Goals of each final evaluation.
        payload: The head's part of the run folder (``pack``), None when it has none.
        scratch: The workers' scratch folder; None for their temp dir.
        shared_dir: The run folder as the workers see it on a shared disk; None to work in
            scratch and return the folder.

    Returns:
        ``failed`` and ``lost`` as ``scheduler._Job`` left them, ``node`` (this worker's
        address), ``seconds``, ``run_dir`` (the folder as written here) and, without a
        shared disk, ``folder`` (the run folder archived).
    """
    t0 = time.monotonic()
    spec = RunSpec(**{**spec_fields, "sets": tuple(spec_fields["sets"])})
    if shared_dir is not None:
        run_dir = Path(shared_dir)
    else:
        run_dir = Path(scratch or tempfile.gettempdir()) / SCRATCH / key / spec.name
        run_dir.parent.mkdir(parents=True, exist_ok=True)
        _stage(run_dir, payload)
    job = _Job(spec, run_dir, eval_episodes, preexec_fn=_die_with_parent)
    while job.advance():
        time.sleep(0.2)
    result: dict[str, Any] = {"failed": job.failed, "lost": job.lost,
                              "node": ray.util.get_node_ip_address(), "run_dir": str(run_dir),
                              "seconds": time.monotonic() - t0}
    if job.failed is None:
        drop_resume_replay(run_dir)
    if shared_dir is None:
        result["folder"] = pack(run_dir)
        shutil.rmtree(run_dir)  # the head holds it now; a retry starts from the head's copy
        with contextlib.suppress(OSError):  # the grid's folder, once its last run is gone
            run_dir.parent.rmdir()
    return result


def scratch_key(out: Path) -> str:
    """The name of a grid's scratch folder on the workers: this machine and the grid's
    folder here, so two grids (or two heads) never share one."""
    return hashlib.sha1(f"{socket.gethostname()}:{out.resolve()}".encode()).hexdigest()[:12]


class RayBackend:
    """``scheduler.GridBackend`` on Ray: one task per run, ``cpus_per_run`` CPUs each, as
    many at once as the cluster has CPUs for (workers that join later are used too).

    Ray's own task retry is off (``max_retries=0``): ``run_grid`` retries a lost run itself,
    so that every retry is printed, noted in the run's provenance and resumes from the last
    checkpoint it can find rather than from nothing.
    """

    def __init__(self, out: Path, cpus_per_run: float = 1, shared_root: Path | None = None,
                 scratch: str | None = None) -> None:
        """Run the grid whose folders go under ``out`` (this machine's ``<root>/<grid>``).

        Args:
            out: The grid's folder here.
            cpus_per_run: The CPUs each task reserves.
            shared_root: Where the workers see ``out``'s parent (``--root``) on a disk they
                share with this machine; None to ship each run folder back.
            scratch: The workers' scratch folder (default: their temp dir).
        """
        self.out, self.cpus, self.scratch = out, cpus_per_run, scratch
        self.shared = None if shared_root is None else shared_root / out.name
        self.key = scratch_key(out)
        self.remote = ray.remote(attempt).options(num_cpus=cpus_per_run, max_retries=0)
        self.tasks: dict[ray.ObjectRef, tuple[RunSpec, Path]] = {}

    def describe(self) -> str:
        """The cluster's CPUs, the CPUs a run takes and where results land."""
        where = f"written to {self.shared} by the workers" if self.shared else \
            "each run folder shipped back here"
        return (f"Ray tasks of {self.cpus:g} CPU each on {_cpus()} CPUs ({where})")

    def has_room(self) -> bool:
        """Fewer tasks in flight than the cluster has room for now."""
        return len(self.tasks) < max(1, int(_cpus() // self.cpus))

    def busy(self) -> bool:
        """Whether a task is in flight."""
        return bool(self.tasks)

    def submit(self, spec: RunSpec, run_dir: Path, eval_episodes: int) -> None:
        """Send a task for the run, with what this machine holds of its folder."""
        payload = pack(run_dir) if self.shared is None and run_dir.is_dir() else None
        shared_dir = None if self.shared is None else str(self.shared / spec.name)
        ref = self.remote.remote(asdict(spec), self.key, eval_episodes, payload, self.scratch,
                                 shared_dir)
        self.tasks[ref] = (spec, run_dir)

    def poll(self) -> list[RunOutcome]:
        """The tasks that ended within half a second, their folders unpacked here."""
        if not self.tasks:
            return []
        ready, _ = ray.wait(list(self.tasks), num_returns=len(self.tasks), timeout=0.5)
        return [self._outcome(ref, *self.tasks.pop(ref)) for ref in ready]

    def _outcome(self, ref: ray.ObjectRef, spec: RunSpec, run_dir: Path) -> RunOutcome:
        """What the task returned, or how it was lost; its folder put in place here."""
        try:
            result = ray.get(ref)
        except ray.exceptions.RayTaskError as exc:  # the task's own code raised
            return RunOutcome(spec, f"the Ray task raised {type(exc.cause).__name__}: "
                              f"{exc.cause}")
        except ray.exceptions.RayError as exc:  # the worker or its node died under it
            return RunOutcome(spec, f"{type(exc).__name__}: the Ray worker running it died",
                              lost=True)
        if "folder" in result:
            unpack(result["folder"], run_dir)
        rewrite_paths(run_dir, result["run_dir"], str(run_dir))
        return RunOutcome(spec, result["failed"], result["lost"], result["seconds"],
                          result["node"])

    def stop(self) -> None:
        """Cancel every task in flight; their workers are ended, and their runs with them."""
        for ref in self.tasks:
            ray.cancel(ref, force=True)
        self.tasks.clear()
