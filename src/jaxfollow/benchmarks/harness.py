"""The benchmarks' shared timer, metadata and result format.

Timing a function (:func:`time_fn`)
    1. ``compile_s``: for a jitted function (one with ``.lower``), the wall
       time of ``fn.lower(*args).compile()`` (trace, lower, XLA compile); the
       compiled executable is what is then called (and, with
       ``return_executable``, returned).  ``None`` for any other callable, or
       with ``aot=False`` (then the first call includes the compile).
    2. ``first_call_s``: the first call, through :func:`jax.block_until_ready`.
    3. ``warmup`` untimed calls.  With ``budget_s``, the first of them is timed
       to set the repeat count: ``budget_s`` / its duration, clamped to
       ``[repeats, max_repeats]``; a slow function gets fewer warm-up calls
       (those that fit a quarter of ``budget_s``, at least that one).
    4. ``repeats`` timed calls, each through :func:`jax.block_until_ready`:
       wall time (``time.perf_counter``) and process CPU time
       (``time.process_time``, all threads of the process) per call.

:class:`Timing` holds the samples and derives ``min_s``, ``mean_s``,
``p50_s``, ``p90_s``, ``p99_s``, ``max_s`` (seconds; percentiles by linear
interpolation between order statistics, ``numpy.percentile``'s default) and
``cpu_min_s``, ``cpu_p50_s``.

Comparing functions (:func:`interleaved`): one round calls every case once,
in an order rotated each round, so that the load of a shared machine falls on
all of them alike; compare their p50s as ratios.

Result file (:func:`write_json`, :func:`read_json`): one JSON object ::

    {
      "schema": "jaxfollow.benchmark/1",        # SCHEMA
      "benchmark": str,                         # e.g. "world_throughput"
      "created_utc": str,                       # ISO 8601, seconds
      "metadata": {...},                        # metadata(): the keys of METADATA_KEYS
      "settings": {str: JSON value},            # the run's arguments
      "results": [                              # one per measured case
        {"name": str,                           # what was measured
         "params": {str: JSON scalar},          # the case (mode, episodes, batch, ...)
         "metrics": {str: number | null},       # figures derived from the timing (env-steps/s, ...)
         "timing": null | {                     # Timing.to_dict()
             "samples_s": [float], "cpu_samples_s": [float],
             "compile_s": float | null, "first_call_s": float, "warmup": int,
             "repeats": int, "min_s", "mean_s", "p50_s", "p90_s", "p99_s", "max_s",
             "cpu_min_s", "cpu_p50_s": float}}
      ],
      "summary": {str: JSON value}              # run-level figures (ratios, checks)
    }

:func:`markdown_table` renders results as a markdown table through
:func:`jaxfollow.eval.tables.markdown_table` (:func:`table_rows` makes the row
dicts: a column's key is looked up in ``params``, then ``metrics``, then the
timing's statistics).

Numbers depend on the machine and on what else runs on it; the metadata
records the machine, the devices and the versions.
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import math
import os
import platform
import time
from importlib import metadata as _pkg_metadata
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

SCHEMA = "jaxfollow.benchmark/1"
METADATA_KEYS = (
    "python", "jax", "jaxlib", "flax", "numpy", "numba", "platform", "machine", "cpu_model", "cpu_count",
    "cpus_usable", "xla_flags", "jax_backend", "device_count", "device_kind", "devices", "git_commit",
)
_STAT_KEYS = ("min_s", "mean_s", "p50_s", "p90_s", "p99_s", "max_s", "cpu_min_s", "cpu_p50_s")


@dataclasses.dataclass(frozen=True)
class Timing:
    """Samples of one timed function (seconds) and their statistics.

    ``samples_s``, ``cpu_samples_s``: wall and process CPU time of each of the
    ``repeats`` timed calls; ``compile_s``: ahead-of-time compile (``None``
    where none was done); ``first_call_s``: the first call; ``warmup``: the
    untimed calls between the first and the timed ones.
    """

    samples_s: tuple[float, ...]
    cpu_samples_s: tuple[float, ...]
    compile_s: float | None
    first_call_s: float
    warmup: int

    def __post_init__(self):
        if len(self.samples_s) == 0:
            raise ValueError("Timing needs at least one sample (repeats >= 1)")
        if len(self.cpu_samples_s) != len(self.samples_s):
            raise ValueError(f"Timing: {len(self.cpu_samples_s)} CPU samples for {len(self.samples_s)} wall samples")
        object.__setattr__(self, "samples_s", tuple(float(s) for s in self.samples_s))
        object.__setattr__(self, "cpu_samples_s", tuple(float(s) for s in self.cpu_samples_s))

    @property
    def repeats(self) -> int:
        return len(self.samples_s)

    def percentile(self, q: float) -> float:
        """The ``q``-th percentile (0..100) of the wall samples, seconds."""
        return float(np.percentile(np.asarray(self.samples_s), q))

    @property
    def min_s(self) -> float:
        return min(self.samples_s)

    @property
    def max_s(self) -> float:
        return max(self.samples_s)

    @property
    def mean_s(self) -> float:
        return float(np.mean(self.samples_s))

    @property
    def p50_s(self) -> float:
        return self.percentile(50)

    @property
    def p90_s(self) -> float:
        return self.percentile(90)

    @property
    def p99_s(self) -> float:
        return self.percentile(99)

    @property
    def cpu_min_s(self) -> float:
        return min(self.cpu_samples_s)

    @property
    def cpu_p50_s(self) -> float:
        return float(np.percentile(np.asarray(self.cpu_samples_s), 50))

    def to_dict(self) -> dict[str, Any]:
        """The JSON form: the samples, the settings and the statistics."""
        d = {"samples_s": list(self.samples_s), "cpu_samples_s": list(self.cpu_samples_s),
             "compile_s": self.compile_s, "first_call_s": self.first_call_s, "warmup": self.warmup,
             "repeats": self.repeats}
        d.update({k: getattr(self, k) for k in _STAT_KEYS})
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "Timing":
        """Inverse of :meth:`to_dict` (the statistics are derived again from the samples)."""
        missing = [k for k in ("samples_s", "cpu_samples_s", "compile_s", "first_call_s", "warmup") if k not in d]
        if missing:
            raise ValueError(f"timing record lacks {missing}")
        return cls(tuple(d["samples_s"]), tuple(d["cpu_samples_s"]), d["compile_s"], d["first_call_s"], int(d["warmup"]))


@dataclasses.dataclass(frozen=True)
class Result:
    """One measured case: ``name``, its ``params``, derived ``metrics`` and the ``timing`` (or ``None``)."""

    name: str
    params: dict[str, Any] = dataclasses.field(default_factory=dict)
    metrics: dict[str, Any] = dataclasses.field(default_factory=dict)
    timing: Timing | None = None

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "params": dict(self.params), "metrics": dict(self.metrics),
                "timing": None if self.timing is None else self.timing.to_dict()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "Result":
        if "name" not in d:
            raise ValueError(f"result record lacks 'name': {sorted(d)}")
        t = d.get("timing")
        return cls(d["name"], dict(d.get("params", {})), dict(d.get("metrics", {})),
                   None if t is None else Timing.from_dict(t))

    def get(self, key: str, default=None):
        """``key`` from ``params``, then ``metrics``, then the timing's statistics."""
        if key in self.params:
            return self.params[key]
        if key in self.metrics:
            return self.metrics[key]
        if self.timing is not None and key in _STAT_KEYS + ("compile_s", "first_call_s", "repeats", "warmup"):
            return getattr(self.timing, key)
        return default


def time_fn(fn: Callable, *args, warmup: int = 3, repeats: int = 50, aot: bool = True,
            budget_s: float | None = None, max_repeats: int | None = None, return_executable: bool = False,
            clock: Callable[[], float] = time.perf_counter,
            cpu_clock: Callable[[], float] = time.process_time):
    """Time ``fn(*args)``: compile (jitted ``fn``, ``aot``), first call, ``warmup`` untimed, ``repeats`` timed calls.

    Every call's result goes through :func:`jax.block_until_ready`.  With
    ``aot`` and a jitted ``fn`` the calls go to ``fn.lower(*args).compile()``
    (positional array/pytree arguments only; ``aot=False`` for static ones).
    With ``budget_s`` (seconds of timed calls) the repeat count follows from
    one warm call, between ``repeats`` and ``max_repeats`` (default
    ``repeats``), and that call is the first warm-up (module docstring).
    ``clock`` and ``cpu_clock`` (seconds) are for tests.

    Returns the :class:`Timing`; with ``return_executable`` ``(timing, callable
    that was timed)``: the compiled executable, or ``fn`` where none was compiled.
    """
    if warmup < 0:
        raise ValueError(f"warmup must be >= 0, got {warmup}")
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    if budget_s is not None and not budget_s > 0:
        raise ValueError(f"budget_s must be > 0 seconds, got {budget_s}")
    if max_repeats is not None and (budget_s is None or max_repeats < repeats):
        raise ValueError(f"max_repeats ({max_repeats}) needs budget_s and must be >= repeats ({repeats})")
    import jax  # here, not at import: a benchmark may set XLA_FLAGS after importing the harness

    _block = jax.block_until_ready
    compile_s = None
    if aot and hasattr(fn, "lower"):
        t0 = clock()
        fn = fn.lower(*args).compile()
        compile_s = clock() - t0
    t0 = clock()
    _block(fn(*args))
    first_call_s = clock() - t0
    done = 0
    if budget_s is not None:
        t0 = clock()
        _block(fn(*args))
        est = max(clock() - t0, 1e-9)
        repeats = int(min(max(budget_s / est, repeats), repeats if max_repeats is None else max_repeats))
        warmup, done = max(1, min(warmup, int(budget_s / (4 * est)))), 1
    for _ in range(warmup - done):
        _block(fn(*args))
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = clock(), cpu_clock()
        _block(fn(*args))
        t1, c1 = clock(), cpu_clock()
        wall.append(t1 - t0)
        cpu.append(c1 - c0)
    timing = Timing(tuple(wall), tuple(cpu), compile_s, first_call_s, warmup)
    return (timing, fn) if return_executable else timing


def interleaved(cases: dict[str, tuple[Callable, tuple]], rounds: int = 50, warmup: int = 2,
                budget_s: float | None = None, clock: Callable[[], float] = time.perf_counter,
                cpu_clock: Callable[[], float] = time.process_time) -> dict[str, Timing]:
    """Time several functions A/B-style: ``rounds`` rounds, each calling every case once, through
    :func:`jax.block_until_ready`, the order rotated by one each round (no case always runs first).

    On a shared machine the load drifts; interleaving gives every case the same
    load, so the ratios of their percentiles are fair even when the absolute
    times are not.  ``cases``: ``name -> (fn, args)``; ``warmup`` untimed
    rounds first (the first includes any compile: compile ahead of time to
    measure it apart).  With ``budget_s`` the rounds stop once that many
    seconds of timed rounds have passed (at least 3 rounds).  Returns
    ``name -> Timing`` (``compile_s`` ``None``; ``first_call_s`` the first
    warm-up call, or the first timed one without warm-up).
    """
    if not cases:
        raise ValueError("interleaved needs at least one case")
    if rounds < 1 or warmup < 0:
        raise ValueError(f"interleaved: need rounds >= 1 and warmup >= 0, got rounds={rounds}, warmup={warmup}")
    import jax

    names = list(cases)
    first: dict[str, float] = {}
    wall: dict[str, list] = {n: [] for n in names}
    cpu: dict[str, list] = {n: [] for n in names}
    for _ in range(warmup):
        for n in names:
            fn, args = cases[n]
            t0 = clock()
            jax.block_until_ready(fn(*args))
            first.setdefault(n, clock() - t0)
    start = clock()
    for r in range(rounds):
        k = r % len(names)
        for n in names[k:] + names[:k]:
            fn, args = cases[n]
            t0, c0 = clock(), cpu_clock()
            jax.block_until_ready(fn(*args))
            t1, c1 = clock(), cpu_clock()
            wall[n].append(t1 - t0)
            cpu[n].append(c1 - c0)
        if budget_s is not None and r >= 2 and clock() - start > budget_s:
            break
    return {n: Timing(tuple(wall[n]), tuple(cpu[n]), None, first.get(n, wall[n][0]), warmup) for n in names}


def kernel_profile(fn: Callable, *args, reps: int = 3) -> list[tuple[str, float]]:
    """Wall time per XLA kernel of ``fn(*args)``, ns per call, largest first, from a :mod:`jax.profiler` trace.

    ``fn`` is called once untimed (the compile), then ``reps`` times inside the
    trace; every kernel of an XLA:CPU executable appears as an event on the
    host plane with an ``hlo_op`` stat (its HLO instruction: ``dot.12``,
    ``ynn_fusion.3``, ...); the other events (Python, dispatch, thread pool)
    are left out, and so are control-flow ops (``while``, ``conditional``,
    ``call``), whose events enclose the kernels of their bodies.
    Reads the trace with jaxlib's ``ProfileData`` (``jax._src.lib``; not a
    stable API).  Writes the trace to a temporary folder, removed after.
    """
    import collections
    import glob
    import tempfile

    import jax
    from jax._src.lib import _profile_data

    if reps < 1:
        raise ValueError(f"kernel_profile: reps must be >= 1, got {reps}")
    jax.block_until_ready(fn(*args))
    with tempfile.TemporaryDirectory() as d:
        jax.profiler.start_trace(d)
        for _ in range(reps):
            jax.block_until_ready(fn(*args))
        jax.profiler.stop_trace()
        files = sorted(glob.glob(os.path.join(d, "**", "*.xplane.pb"), recursive=True))
        data = _profile_data.ProfileData.from_file(files[-1])
    total: collections.Counter = collections.Counter()
    for plane in data.planes:
        for line in plane.lines:
            for ev in line.events:
                op = dict(ev.stats).get("hlo_op")
                if op is not None and op.split(".")[0] not in ("while", "conditional", "call"):
                    total[op] += ev.duration_ns
    return [(name, ns / reps) for name, ns in total.most_common()]


# ----------------------------------------------------------------------------- metadata

def _version(pkg: str) -> str | None:
    try:
        return _pkg_metadata.version(pkg)
    except _pkg_metadata.PackageNotFoundError:
        return None


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def metadata() -> dict[str, Any]:
    """The machine, the devices jax sees and the versions: a dict with the keys of :data:`METADATA_KEYS`."""
    import jax

    from jaxfollow.eval.results_doc import git_commit

    devs = jax.devices()
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        usable = os.cpu_count()
    return {
        "python": platform.python_version(),
        "jax": jax.__version__,
        "jaxlib": _version("jaxlib"),
        "flax": _version("flax"),
        "numpy": np.__version__,
        "numba": _version("numba"),
        "platform": platform.platform(),
        "machine": platform.machine(),
        "cpu_model": _cpu_model(),
        "cpu_count": os.cpu_count(),
        "cpus_usable": usable,
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
        "jax_backend": jax.default_backend(),
        "device_count": len(devs),
        "device_kind": devs[0].device_kind,
        "devices": [str(d) for d in devs],
        "git_commit": git_commit(Path(__file__).resolve().parent, short=False),
    }


# ----------------------------------------------------------------------------- result file

def _finite(x):
    """JSON has no inf/nan: they are written as null."""
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    if isinstance(x, np.generic):
        return _finite(x.item())
    return x


def to_document(results: Sequence[Result], *, benchmark: str, settings: dict | None = None,
                summary: dict | None = None, meta: dict | None = None) -> dict[str, Any]:
    """The JSON object of the module docstring (``meta`` defaults to :func:`metadata`)."""
    if not benchmark:
        raise ValueError("benchmark name must be a non-empty string")
    return _finite({
        "schema": SCHEMA,
        "benchmark": benchmark,
        "created_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "metadata": metadata() if meta is None else dict(meta),
        "settings": dict(settings or {}),
        "results": [r.to_dict() for r in results],
        "summary": dict(summary or {}),
    })


def write_json(path: str | os.PathLike, results: Sequence[Result], *, benchmark: str, settings: dict | None = None,
               summary: dict | None = None, meta: dict | None = None) -> dict[str, Any]:
    """Write the results as the schema's JSON object to ``path`` (folders created); returns the object."""
    doc = to_document(results, benchmark=benchmark, settings=settings, summary=summary, meta=meta)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=1) + "\n")
    return doc


def read_json(path: str | os.PathLike) -> tuple[dict[str, Any], list[Result]]:
    """The document and its results as :class:`Result` objects; ValueError for another schema."""
    doc = json.loads(Path(path).read_text())
    if doc.get("schema") != SCHEMA:
        raise ValueError(f"{path}: schema {doc.get('schema')!r}, expected {SCHEMA!r}")
    missing = [k for k in ("benchmark", "metadata", "settings", "results", "summary") if k not in doc]
    if missing:
        raise ValueError(f"{path}: benchmark document lacks {missing}")
    return doc, [Result.from_dict(r) for r in doc["results"]]


# ----------------------------------------------------------------------------- table

def table_rows(results: Sequence[Result], keys: Sequence[str]) -> list[dict[str, Any]]:
    """One dict per result, ``key -> value`` for ``keys``: ``"name"`` gives the name, any other key :meth:`Result.get`."""
    return [{k: r.name if k == "name" else r.get(k) for k in keys} for r in results]


def markdown_table(results: Sequence[Result], columns: Sequence[tuple[str, str, str]]) -> str:
    """A markdown table: one row per result, ``columns`` as ``(header, key, format spec)``.

    Written by :func:`jaxfollow.eval.tables.markdown_table` on :func:`table_rows`;
    an empty format spec shows ``str(value)``, a missing value or ``None`` an
    empty cell.  Each key appears in one column only.
    """
    from jaxfollow.eval.tables import markdown_table as _table

    if not columns:
        raise ValueError("markdown_table needs at least one column")
    keys = [key for _, key, _ in columns]
    dup = sorted({k for k in keys if keys.count(k) > 1})
    if dup:
        raise ValueError(f"markdown_table: key(s) {dup} in more than one column")
    return _table(table_rows(results, keys), keys, headers={key: h for h, key, _ in columns},
                  formats={key: spec or str for _, key, spec in columns})
