"""The machine limits that bound batch-1 inference: memory bandwidth and matmul FLOP/s.

* :func:`bandwidth` — GB/s (1e9 bytes/s) of a large float32 array
  (``mbytes`` MB, far beyond the caches) read by a sum and copied
  (read + write counted), in numpy and in jitted JAX.  Reading the weights
  once per call bounds a batch-1 forward from below:
  ``weight_bytes / read_GB/s``.
* :func:`matmul_flops` — FLOP/s (``2 M K N`` per product) of jitted
  ``(M, K) x (K, N)`` matmuls at the model's shapes (``K = 512, N = 2048``:
  STPOTR's pose-stream FFN at paper size), float32 and bfloat16 inputs
  (``preferred_element_type=float32``: bf16 storage with f32 accumulation).
* :func:`bound_s` — the lower bound of one call: the larger of the weight
  read time and the compute time (``flops / FLOP/s``).

Every figure is a :class:`benchmarks.harness.Result` (``params``: what was
measured; ``metrics``: ``gb_per_s`` or ``gflop_per_s`` from the fastest call).
"""

from __future__ import annotations

import numpy as np

from jaxfollow.benchmarks import harness


def _np_timing(fn, warmup: int, repeats: int) -> harness.Timing:
    """harness.time_fn on a numpy callable (block_until_ready passes numpy results through)."""
    return harness.time_fn(fn, warmup=warmup, repeats=repeats, aot=False)


def bandwidth(mbytes: int = 256, repeats: int = 10, warmup: int = 2) -> list[harness.Result]:
    """Read (sum) and copy bandwidth of an ``mbytes`` MB float32 array, numpy and jitted JAX.

    Returns four results named ``bandwidth``, ``params`` ``{"lib": "numpy" | "jax", "op": "read" | "copy", "mbytes"}``,
    ``metrics`` ``{"gb_per_s"}`` (bytes moved / fastest call; a copy moves ``2 * mbytes``).
    """
    if mbytes < 1:
        raise ValueError(f"bandwidth: mbytes must be >= 1, got {mbytes}")
    import jax
    import jax.numpy as jnp

    n = mbytes * 1_000_000 // 4
    x = np.random.default_rng(0).standard_normal(n, dtype=np.float32)
    out = np.empty_like(x)
    xj = jnp.asarray(x)
    cases = [
        ("numpy", "read", 1, lambda: float(x.sum())),
        ("numpy", "copy", 2, lambda: np.copyto(out, x)),
        ("jax", "read", 1, (jax.jit(jnp.sum), (xj,))),
        ("jax", "copy", 2, (jax.jit(lambda a: -a), (xj,))),  # a negation: XLA cannot alias a copy away
    ]
    results = []
    for lib, op, moved, fn in cases:
        if isinstance(fn, tuple):
            f, args = fn
            t = harness.time_fn(f, *args, warmup=warmup, repeats=repeats)
        else:
            t = _np_timing(fn, warmup, repeats)
        results.append(harness.Result("bandwidth", {"lib": lib, "op": op, "mbytes": mbytes},
                                      {"gb_per_s": moved * mbytes * 1e6 / t.min_s / 1e9}, t))
    return results


def matmul_flops(rows=(1, 5, 20, 320), k: int = 512, n: int = 2048, dtypes=("float32", "bfloat16"),
                 repeats: int = 20, warmup: int = 3) -> list[harness.Result]:
    """FLOP/s of jitted ``(M, k) x (k, n)`` matmuls for ``M`` in ``rows`` and each input dtype (f32 accumulation).

    Returns results named ``matmul``, ``params`` ``{"m", "k", "n", "dtype"}``,
    ``metrics`` ``{"gflop_per_s"}`` (``2 M k n`` / fastest call / 1e9).
    """
    import jax
    import jax.numpy as jnp

    if any(int(m) < 1 for m in rows) or k < 1 or n < 1:
        raise ValueError(f"matmul_flops: shapes must be positive, got rows={rows}, k={k}, n={n}")
    mm = jax.jit(lambda a, b: jnp.matmul(a, b, preferred_element_type=jnp.float32))
    key = jax.random.PRNGKey(0)
    results = []
    for dt in dtypes:
        w = jax.random.normal(key, (k, n), jnp.float32).astype(dt)
        for m in rows:
            a = jax.random.normal(jax.random.fold_in(key, int(m)), (int(m), k), jnp.float32).astype(dt)
            t = harness.time_fn(mm, a, w, warmup=warmup, repeats=repeats)
            results.append(harness.Result("matmul", {"m": int(m), "k": k, "n": n, "dtype": str(dt)},
                                          {"gflop_per_s": 2.0 * int(m) * k * n / t.min_s / 1e9}, t))
    return results


def peak(results, name: str, metric: str, **where) -> float | None:
    """The largest ``metric`` among ``results`` named ``name`` whose params match ``where`` (None if none)."""
    vals = [r.metrics[metric] for r in results
            if r.name == name and all(r.params.get(k) == v for k, v in where.items()) and r.metrics.get(metric)]
    return max(vals) if vals else None


def flops_at(results, rows: int, dtype: str = "float32") -> float | None:
    """FLOP/s (not G) of the measured matmul whose ``M`` is nearest ``rows`` (log scale), ``dtype`` inputs."""
    cand = [r for r in results if r.name == "matmul" and r.params.get("dtype") == dtype]
    if not cand:
        return None
    best = min(cand, key=lambda r: abs(np.log(r.params["m"]) - np.log(max(rows, 1))))
    return best.metrics["gflop_per_s"] * 1e9


def bound_s(weight_bytes: float, flops: float | None, read_bytes_per_s: float | None,
            flop_per_s: float | None) -> tuple[float | None, str | None]:
    """``(bound seconds, "memory" | "compute")``: the larger of ``weight_bytes / read_bytes_per_s`` and ``flops / flop_per_s``.

    A figure that is missing (``None`` or not positive) is left out; ``(None, None)`` when both are.
    """
    parts = []
    if read_bytes_per_s and read_bytes_per_s > 0 and weight_bytes:
        parts.append((weight_bytes / read_bytes_per_s, "memory"))
    if flop_per_s and flop_per_s > 0 and flops:
        parts.append((flops / flop_per_s, "compute"))
    if not parts:
        return None, None
    return max(parts)


__all__ = ["bandwidth", "matmul_flops", "peak", "flops_at", "bound_s"]
