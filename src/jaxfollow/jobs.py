"""Run child processes that depend on each other on a few workers: the main job's stages side by side.

A :class:`Job` is a command line, the jobs it waits for and a log file.  :func:`run_jobs` starts
each job, in the order given, as soon as the jobs it waits for have finished well and a worker is
free; a job that fails stops new starts (the running ones finish, so nothing they save is lost).
Used by :mod:`jaxfollow.demo` for a full run: on a 2-core machine one stage's XLA compilation,
tracing and plotting (one core each) leave the other core to a stage beside it.  Two trainings side
by side gain nothing over one after the other: one training already keeps both cores busy.
"""

from __future__ import annotations

import dataclasses
import subprocess
import time
from pathlib import Path
from typing import Callable, Sequence


@dataclasses.dataclass(frozen=True)
class Job:
    """One child process.

    Attributes:
      name: unique name (``"stpotr"``, ``"loso:cmu"``).
      cmd: its command line.
      after: names of the jobs that must have finished with exit status 0 first.
      log: file that gets its stdout and stderr (``None``: this process's own).
    """

    name: str
    cmd: tuple[str, ...]
    after: tuple[str, ...] = ()
    log: Path | None = None


@dataclasses.dataclass
class JobResult:
    """How a job ended: ``code`` its exit status (``None``: never started, a job it waits for failed), ``seconds`` wall."""

    code: int | None
    seconds: float = 0.0


def run_jobs(jobs: Sequence[Job], workers: int = 2, on_event: Callable[[str, Job, JobResult | None], None] | None = None,
             poll_s: float = 0.2) -> dict[str, JobResult]:
    """Run ``jobs`` on ``workers`` processes at a time; returns ``{name: JobResult}`` in the order given.

    A job starts when every job of its ``after`` has finished with status 0, earliest in the given
    order first.  After a failure no job starts; the running ones are waited for.  ``on_event(kind,
    job, result)`` is called with ``kind`` ``"start"`` (result ``None``) and ``"end"``.

    Raises:
      ValueError: ``workers`` < 1, two jobs of one name, or an ``after`` naming no job.
    """
    if int(workers) < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    names = [j.name for j in jobs]
    if len(set(names)) != len(names):
        raise ValueError(f"two jobs share a name in {names}")
    unknown = sorted({a for j in jobs for a in j.after} - set(names))
    if unknown:
        raise ValueError(f"jobs wait for unknown jobs {unknown}")
    waiting = list(jobs)
    running: dict[str, tuple[subprocess.Popen, object, float, Job]] = {}
    done: dict[str, JobResult] = {}
    failed = False
    while waiting or running:
        for job in list(waiting):
            if failed or len(running) >= int(workers):
                break
            if all(done.get(a, JobResult(None)).code == 0 for a in job.after):
                out = None
                if job.log is not None:
                    Path(job.log).parent.mkdir(parents=True, exist_ok=True)
                    out = open(job.log, "w")
                proc = subprocess.Popen(list(job.cmd), stdout=out, stderr=subprocess.STDOUT if out else None)
                running[job.name] = (proc, out, time.perf_counter(), job)
                waiting.remove(job)
                if on_event:
                    on_event("start", job, None)
        if not running:  # nothing can start: every waiting job waits for one that failed
            break
        time.sleep(poll_s)
        for name, (proc, out, t0, job) in list(running.items()):
            code = proc.poll()
            if code is None:
                continue
            if out is not None:
                out.close()
            done[name] = JobResult(code, time.perf_counter() - t0)
            del running[name]
            failed = failed or code != 0
            if on_event:
                on_event("end", job, done[name])
    return {n: done.get(n, JobResult(None)) for n in names}


def run_with_progress(jobs: Sequence[Job], workers: int = 2, progress: bool = True, desc: str = "jobs") -> dict[str, JobResult]:
    """:func:`run_jobs` with a progress bar of finished jobs and, for jobs with a log, a line as each starts and ends."""
    import sys

    from tqdm import tqdm

    bar = tqdm(total=len(jobs), desc=desc, unit="job", disable=not progress, file=sys.stdout)
    t0 = time.perf_counter()

    def event(kind: str, job: Job, res: JobResult | None) -> None:
        if kind == "end":
            bar.update(1)
        if job.log is not None:
            if kind == "start":
                what = f"started (log: {job.log})"
            else:
                what = ("done" if res.code == 0 else f"FAILED (exit status {res.code})") + f" in {res.seconds:.0f} s"
            bar.write(f"[{time.perf_counter() - t0:6.0f} s] {job.name} {what}", file=sys.stdout)

    try:
        return run_jobs(jobs, workers=workers, on_event=event)
    finally:
        bar.close()
