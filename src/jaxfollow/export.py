"""Motion predictors for deployment: ONNX graphs run by onnxruntime.

>>> from jaxfollow import export
>>> export.export_onnx(jaxfollow.load_predictor("stpotr-small"), "stpotr-small.onnx")
>>> p = export.load_onnx("stpotr-small.onnx")          # onnxruntime, no JAX compile at load
>>> p.predict(history).joints.shape                     # history (5, 17, 3) or (B, 5, 17, 3) world m
(B, 20, 17, 3)

The graph is :meth:`jaxfollow.predictor.Predictor.joints_fn` whole (model
frame, normalisation, the model, back to the world frame) with the weights
as constants, converted by ``jax2onnx`` (``pip install "jaxfollow[export]"``);
the batch axis is left free.  :class:`OnnxPredictor` checks the history and
completes lost joints exactly as :meth:`Predictor.predict` does and returns
the same ``Prediction``.  Deterministic models only (STPOTR): a sampling
model's draws are made inside the graph by JAX's PRNG, which ONNX has no
operator for (:func:`export_onnx` raises).

``jaxfollow export MODEL --out FILE.onnx`` writes one from the command line;
the latency suite times it next to ``predict()`` (rows ``<model>.onnx``).
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["export_onnx", "load_onnx", "load_model", "OnnxPredictor", "available", "random_history"]

_INPUT = "history"
_OUTPUT = "joints"


def available(modules: tuple[str, ...] = ("jax2onnx", "onnxruntime")) -> str | None:
    """``None`` when ``modules`` import (by default what exporting needs; running a file needs
    ``("onnxruntime",)`` only), else what is missing (a sentence)."""
    missing = []
    for mod in modules:
        try:
            __import__(mod)
        except Exception:  # noqa: BLE001 - any failure to import means unavailable
            missing.append(mod)
    return None if not missing else f"{' and '.join(missing)} not installed (pip install \"jaxfollow[export]\")"


def random_history(batch: int, past: int, seed: int = 0) -> np.ndarray:
    """A random world joint history ``(B, past, 17, 3)`` float32 m: joints about 1 m from the origin, 0.3 m
    apart (plausible bone lengths for ``check_history``); what ``jaxfollow export --check`` and the latency
    suite feed both runtimes."""
    return np.random.default_rng(seed).normal(0.0, 0.3, (batch, past, 17, 3)).astype(np.float32) + np.float32(1.0)


def export_onnx(predictor: Any, path: str | Path, *, opset: int = 23) -> Path:
    """Write ``predictor``'s history -> joints map as an ONNX file; returns the path.

    Input ``history`` ``(B, P, 17, 3)`` float32 world metres (``B`` free), output ``joints``
    ``(B, F, 17, 3)``.  The file's metadata hold ``past_len``, ``future_len``, the model's name and
    its training step (:func:`load_onnx` reads them).

    Raises:
      ValueError: the model samples (``predictor.max_samples != 1``), or the converter is missing.
    """
    import jax
    import jax.numpy as jnp

    why = available()
    if why:
        raise ValueError(f"export_onnx: {why}")
    if predictor.max_samples != 1:
        raise ValueError(f"export_onnx: model {predictor.config['model'].get('name')!r} draws samples inside the "
                         "graph (JAX's PRNG has no ONNX operator); only deterministic models export")
    from jax2onnx import to_onnx

    variables = jax.tree_util.tree_map(jnp.asarray, predictor.inference_variables)
    key = jax.random.PRNGKey(0)

    def fn(history):
        return predictor.joints_fn(variables, history, key, 1)[:, 0]

    # jax2onnx loads every plugin on first use and logs a traceback for each one it cannot load (its dm-pix
    # image plugins under this JAX), and onnx_ir warns of each intermediate shape value it leaves untyped;
    # neither concerns this graph, so only their errors are let through
    loggers = [logging.getLogger(name) for name in ("jax2onnx", "onnx_ir")]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(logging.ERROR)
    # jax2onnx's plugins, imported on first use, replace some jax.numpy functions for good (jnp.cumsum
    # then refuses a positional axis): whatever they replace is put back after the conversion
    modules = (jnp, jax.lax)
    before = [dict(vars(m)) for m in modules]
    try:
        model = to_onnx(fn, [("B", predictor.past_len, 17, 3)], model_name="jaxfollow_predictor", opset=int(opset),
                        input_names=[_INPUT], output_names=[_OUTPUT])
    finally:
        for lg, lv in zip(loggers, levels):
            lg.setLevel(lv)
        for m, old in zip(modules, before):
            for name, value in old.items():
                if vars(m).get(name) is not value:
                    setattr(m, name, value)
    meta = {"past_len": predictor.past_len, "future_len": predictor.future_len,
            "model": str(predictor.config["model"].get("name")), "step": predictor.step,
            "source": str(predictor.path) if predictor.path is not None else "random"}
    for k, v in meta.items():
        entry = model.metadata_props.add()
        entry.key, entry.value = f"jaxfollow.{k}", json.dumps(v)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(model.SerializeToString())
    return path


class OnnxPredictor:
    """An exported predictor run by ``onnxruntime`` (build with :func:`load_onnx`).

    ``predict(history, valid=None)`` as :meth:`jaxfollow.predictor.Predictor.predict` with one
    prediction per history; ``past_len``, ``future_len``, ``meta`` (the file's metadata), ``session``.
    """

    max_samples = 1

    def __init__(self, session: Any, meta: dict, path: Path):
        self.session, self.meta, self.path = session, meta, path
        self.past_len, self.future_len = int(meta["past_len"]), int(meta["future_len"])

    def predict(self, history, n_samples: int | None = None, key: Any = None, valid: Any = None) -> Any:
        """World history ``(P, 17, 3)`` / ``(B, P, 17, 3)`` m -> ``Prediction`` (``.joints (B, F, 17, 3)``).

        Raises:
          ValueError: a bad history or mask (:func:`jaxfollow.predictor.check_history`), or
            ``n_samples`` other than ``None`` / 1.
        """
        from jaxfollow.predictor import _prediction_cls, check_history

        if n_samples not in (None, 1):
            raise ValueError(f"OnnxPredictor.predict: an exported model gives one prediction, got n_samples={n_samples}")
        h = check_history(history, self.past_len, valid)
        joints = self.session.run([_OUTPUT], {_INPUT: np.ascontiguousarray(h, np.float32)})[0]
        if n_samples == 1:
            joints = joints[:, None]
        return _prediction_cls().from_joints(joints)

    __call__ = predict


def load_onnx(path: str | Path, threads: int | None = None) -> OnnxPredictor:
    """An :class:`OnnxPredictor` for a file of :func:`export_onnx` (``threads``: onnxruntime's intra-op
    threads, default its own choice).

    Raises:
      ValueError: a missing file, one onnxruntime cannot read, or one without jaxfollow's metadata.
    """
    why = available(("onnxruntime",))  # a robot running the file needs no converter
    if why:
        raise ValueError(f"load_onnx: {why}")
    import onnxruntime as ort

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"load_onnx: {path} does not exist")
    opts = ort.SessionOptions()
    if threads is not None:
        opts.intra_op_num_threads = int(threads)
    try:
        session = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
    except Exception as e:  # noqa: BLE001 - onnxruntime raises its own exception types
        raise ValueError(f"load_onnx: {path} is not a readable ONNX model: {e}") from None
    props = session.get_modelmeta().custom_metadata_map
    try:
        meta = {k[len("jaxfollow."):]: json.loads(v) for k, v in props.items() if k.startswith("jaxfollow.")}
        meta["past_len"], meta["future_len"]
    except (KeyError, ValueError):
        raise ValueError(f"load_onnx: {path} was not written by jaxfollow.export.export_onnx (no past_len / "
                         "future_len metadata)") from None
    return OnnxPredictor(session, meta, path)


def load_model(model: str | Path) -> Any:
    """A ``.onnx`` file of :func:`export_onnx` as an :class:`OnnxPredictor`, anything else (a run folder,
    a shipped model's name) by :func:`jaxfollow.load_predictor`."""
    if str(model).endswith(".onnx"):
        return load_onnx(model)
    from jaxfollow.predictor import load_predictor

    return load_predictor(model)
