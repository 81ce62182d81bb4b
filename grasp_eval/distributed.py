"""Episodes fanned out over processes and machines (``grasp_scenario batch|bench --workers N``,
``--ray ADDRESS``).

A lockstep episode is deterministic and independent of every other, so a batch is a map over
(scenario, seed). Each episode runs as its own ``grasp_scenario run ... --json`` process, on a
ROS domain no other episode on that host uses (Fast DDS derives a domain's ports from its id,
so graphs on different domains never meet); the merged list is in the order of the episodes,
identical to a serial run. A worker that dies, writes no result or is lost with its machine is
that episode's failure, never dropped.

Ray is the engine for many machines (the one robot-learning clusters run): ``--ray auto``
joins the cluster ``ray start`` made on this host, ``--ray local`` starts a private one here,
``--ray HOST:PORT`` or ``ray://HOST:10001`` joins a remote head. Every node of the cluster needs
this project installed at the same commit (``make install``) and the GL libraries MuJoCo
renders with; the episode's process is started with that node's Python.
"""

from __future__ import annotations

import fcntl
import json
import os
import subprocess
import sys
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path

from quadruped_grasp.signals import unblock_stop_signals

MAX_DOMAIN = 232  # the highest ROS_DOMAIN_ID Fast DDS maps to valid ports on Linux


class DomainClaim:
    """A ROS domain held for one episode on this host: an exclusive lock on a file per id, so
    episodes started by different processes (Ray workers, several batches) never share one.
    The lock goes with the process, also when it dies."""

    def __init__(self, base: int = 100, lock_dir: Path | None = None):
        self.lock_dir = Path(lock_dir or tempfile.gettempdir()) / "grasp_scenario_domains"
        self.lock_dir.mkdir(parents=True, exist_ok=True)
        self.domain: int | None = None
        self._file = None
        for k in range(MAX_DOMAIN + 1):
            domain = (base + k) % (MAX_DOMAIN + 1)
            f = open(self.lock_dir / f"{domain}.lock", "w")  # noqa: SIM115 (held while claimed)
            try:
                fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                f.close()
                continue
            self.domain, self._file = domain, f
            return
        raise RuntimeError(f"no free ROS domain on this host ({self.lock_dir} holds them all)")

    def release(self) -> None:
        if self._file is not None:
            fcntl.flock(self._file, fcntl.LOCK_UN)
            self._file.close()
            self._file = None

    def __enter__(self) -> DomainClaim:
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def episode_command(run_args: Sequence[str], domain: int, out: Path) -> list[str]:
    """The process of one episode: ``grasp_scenario run`` with this host's Python."""
    run = [sys.executable, "-m", "grasp_eval.scenario_runner", "run", *run_args]
    return [*run, "--domain", str(domain), "--json", str(out)]


def run_episode_process(run_args: Sequence[str], base_domain: int = 100) -> dict:
    """One episode in a process of its own on a domain claimed here; its result as a dict.
    Raises RuntimeError (with the process's last output) when it leaves no result."""
    with DomainClaim(base_domain) as claim, tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "result.json"
        proc = subprocess.run(
            episode_command(run_args, claim.domain, out),
            preexec_fn=unblock_stop_signals,  # Ray workers block SIGINT; children inherit it
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
            check=False,
        )
        try:
            return json.loads(out.read_text())
        except (OSError, ValueError) as exc:
            tail = proc.stderr.strip().splitlines()[-3:]
            raise RuntimeError(
                f"worker on {os.uname().nodename} exited with code {proc.returncode} without a "
                f"result ({exc}){': ' + ' | '.join(tail) if tail else ''}"
            ) from None


def ray_available() -> bool:
    try:
        import ray  # noqa: F401
    except ImportError:
        return False
    return True


def run_on_ray(
    jobs: Sequence[Sequence[str]],
    address: str,
    cpus_per_episode: float = 1.0,
    base_domain: int = 100,
    on_result: Callable[[int, dict | None, str | None], None] | None = None,
    episode: Callable[[Sequence[str], int], dict] = run_episode_process,
) -> list[tuple[dict | None, str | None]]:
    """Each job (``grasp_scenario run`` arguments) as a Ray task running ``episode(job,
    base_domain)``; (result, None) or (None, why) per job, in the order of ``jobs``.
    ``on_result(index, result, why)`` as each finishes."""
    try:
        import ray
    except ImportError as exc:
        raise RuntimeError("--ray needs the ray package (pip install ray)") from exc
    started_here = not ray.is_initialized()
    if started_here:
        kwargs = dict(address=address, include_dashboard=False, log_to_driver=False)
        if address == "local":  # a private cluster: keep its shared-memory store small
            kwargs["object_store_memory"] = 100 * 1024 * 1024
        ray.init(**kwargs)
    try:
        task = ray.remote(num_cpus=cpus_per_episode, max_retries=0)(episode)
        refs = [task.remote(list(job), base_domain) for job in jobs]
        index = {ref: k for k, ref in enumerate(refs)}
        out: list[tuple[dict | None, str | None]] = [(None, "not run")] * len(jobs)
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            k = index[done[0]]
            try:
                out[k] = (ray.get(done[0]), None)
            except Exception as exc:  # a task error, a lost worker or node: that episode's
                why = getattr(exc, "cause", None) or exc
                out[k] = (None, f"ray: {type(why).__name__}: {why}")
            if on_result is not None:
                on_result(k, *out[k])
        return out
    finally:
        if started_here:
            ray.shutdown()
