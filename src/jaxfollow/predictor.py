"""Trained motion predictors behind one call: ``load_predictor`` and ``predict``.

>>> predictor = jaxfollow.load_predictor("runs/demo/stpotr")      # a run directory
>>> out = jaxfollow.predict(history, model=predictor)             # history (5, 17, 3) or (B, 5, 17, 3)
>>> out.joints.shape, out.trajectory.shape, out.pose.shape
((B, 20, 17, 3), (B, 20, 3), (B, 20, 16, 3))
>>> jaxfollow.predict(history, model=predictor, n_samples=1).joints.shape   # a samples axis
(B, 1, 20, 17, 3)

The history is world-frame joints in metres (z-up, the 17-joint order of
``jaxfollow.skeleton``), 10 Hz; the prediction comes back in the same frame
(thesis §2.3: the model predicts the hip trajectory and the hip-relative pose
relative to the last observed hip, turned to the person's heading when the
config's ``data.canonical`` says so; ``predict`` undoes that and the
normalisation with the run's :class:`~jaxfollow.training.preprocess.Preprocessor`,
the one its training pipeline used).  Each input shape is compiled once, ahead of time, and
cached on the predictor.

Inside your own jitted code (e.g. a control step: observation -> prediction
-> goal -> optimiser -> command in one compiled call) use the traceable map,
with the weights passed as an argument:

>>> step = jax.jit(lambda v, h: planner(predictor.joints_fn(v, h)[:, 0, :, 0, :2]))
>>> step(predictor.inference_variables, history)   # history (B, 5, 17, 3) jax array

Options (config section ``predictor`` or ``load_predictor(options=...)``,
:data:`PREDICTOR_DEFAULTS`): ``compile_cache_dir`` (JAX's persistent compilation cache),
``per_layer_weights`` (the layout of :attr:`Predictor.inference_variables`).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Mapping

import jax
import jax.numpy as jnp
import numpy as np

from jaxfollow import skeleton
from jaxfollow.data.tracker import fill_missing

#: Coordinates beyond this many metres, or a median bone longer than
#: ``_MAX_MEDIAN_BONE_M``, mean the input is not in metres (mm or cm).
_MAX_ABS_M = 100.0
_MAX_MEDIAN_BONE_M = 3.0


#: Inference options: the config's ``predictor`` section (``load_predictor(options=...)`` overrides it).
#: ``compile_cache_dir``: a folder for JAX's persistent compilation cache (``None``: off).  Set, the
#: ahead-of-time compile of :meth:`Predictor.compiled` is read back from disk in a later process
#: (paper-size STPOTR here: about 16 s cold, 2 s warm).  It sets the *process-wide* option
#: ``jax_compilation_cache_dir``, so every later compile of the process uses that cache too.
#: ``per_layer_weights``: :attr:`Predictor.inference_variables` (what :meth:`Predictor.predict` runs) hold
#: the transformer layer stacks split per layer (``task.inference_layout``): the same numbers, no weight
#: slice copied per layer and call (paper-size STPOTR at batch 1: docs/experiments.md); ``False``: the
#: checkpoint's stacked layout.
PREDICTOR_DEFAULTS: dict[str, Any] = {"compile_cache_dir": None, "per_layer_weights": True}


def predictor_options(config: Mapping | None = None, overrides: Mapping | None = None) -> dict:
    """:data:`PREDICTOR_DEFAULTS` updated by ``config["predictor"]`` and then ``overrides`` (validated).

    Raises:
      ValueError: a ``predictor`` section that is not a mapping, an unknown option, or a
        ``compile_cache_dir`` that is neither a folder path nor ``None``.
    """
    section = (config or {}).get("predictor") or {}
    if not isinstance(section, Mapping):
        raise ValueError(f"config section 'predictor' must be a mapping, got {type(section).__name__}")
    opts = {**PREDICTOR_DEFAULTS, **dict(section), **dict(overrides or {})}
    unknown = sorted(set(opts) - set(PREDICTOR_DEFAULTS))
    if unknown:
        raise ValueError(f"unknown predictor option(s) {unknown}; known: {sorted(PREDICTOR_DEFAULTS)}")
    if opts["compile_cache_dir"] is not None and not isinstance(opts["compile_cache_dir"], (str, Path)):
        raise ValueError(f"predictor.compile_cache_dir must be a folder path or null, got {opts['compile_cache_dir']!r}")
    if not isinstance(opts["per_layer_weights"], bool):
        raise ValueError(f"predictor.per_layer_weights must be true or false, got {opts['per_layer_weights']!r}")
    return opts


def use_compile_cache(folder: str | Path | None) -> None:
    """Point JAX's persistent compilation cache at ``folder`` (created; process-wide); ``None`` does nothing."""
    if folder is None:
        return
    folder = Path(folder).expanduser()
    folder.mkdir(parents=True, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(folder))


def random_variables(abstract: Any, seed: int = 0, kernel_std: float = 0.02) -> Any:
    """Random values for a pytree of shapes (``jax.ShapeDtypeStruct`` leaves), drawn by numpy: nothing is compiled.

    By the leaf's name: ``bias`` and ``mean`` 0; ``scale`` and ``var`` 1;
    every other float leaf (kernels, adjacency matrices, embeddings)
    N(0, ``kernel_std``²) (GPT-2 style); integer leaves 0.  These are *not* the
    model's own initialisers (compiling a model's init costs seconds to
    minutes of XLA time on a small CPU): for benchmarks and tests, whose
    predictions are meaningless anyway.
    """
    rng = np.random.default_rng(seed)

    def value(path, leaf):
        name = str(getattr(path[-1], "key", getattr(path[-1], "name", ""))) if path else ""
        if not jnp.issubdtype(leaf.dtype, jnp.floating):  # jnp's test: also the ml_dtypes floats
            return jnp.zeros(leaf.shape, leaf.dtype)
        if name in ("bias", "mean"):
            return jnp.zeros(leaf.shape, leaf.dtype)
        if name in ("scale", "var"):
            return jnp.ones(leaf.shape, leaf.dtype)
        return jnp.asarray(rng.normal(0.0, kernel_std, leaf.shape).astype(np.float32)).astype(leaf.dtype)

    return jax.tree_util.tree_map_with_path(value, abstract)


def _prediction_cls():
    from jaxfollow.models.baselines import Prediction

    return Prediction


def fill_history(history: Any, valid: Any) -> np.ndarray:
    """A history with missing joints -> the completed history ``(B, P, 17, 3)`` float32.

    Args:
      history: ``(P, 17, 3)`` or ``(B, P, 17, 3)`` world joints, metres; any
        value (NaN included) where a joint is missing.
      valid: ``(P, 17)`` (the same mask for every window) or ``(B, P, 17)``
        booleans, ``False`` where a joint is missing.
    Returns:
      the joints completed by :func:`jaxfollow.data.tracker.fill_missing`
      (hip from the hip joints or the nearest frame, the others moved with the
      hip from their nearest valid frame, never-seen joints from a standing pose
      turned to the body's facing); valid joints unchanged.
    Raises:
      ValueError: a mask that is not booleans or of the wrong shape, NaN/inf at
        a valid joint (window, frame and joint named), a frame with no valid
        joint, or no frame where the hip can be placed (hip, and one of the
        left/right hip joints, missing in every frame).
    """
    h = np.asarray(history, dtype=np.float32)
    if h.ndim == 3:
        h = h[None]
    if h.ndim != 4 or h.shape[-2:] != (skeleton.NUM_JOINTS, 3):
        raise ValueError(f"history must have shape (P, 17, 3) or (B, P, 17, 3), got {tuple(np.shape(history))}")
    v = np.asarray(valid)
    if v.dtype != np.bool_:
        raise ValueError(f"valid must be booleans (False where a joint is missing), got dtype {v.dtype}")
    b, p = h.shape[:2]
    if v.shape == (p, skeleton.NUM_JOINTS):
        v = np.broadcast_to(v, (b, p, skeleton.NUM_JOINTS))
    if v.shape != (b, p, skeleton.NUM_JOINTS):
        raise ValueError(f"valid must have shape ({p}, {skeleton.NUM_JOINTS}) or ({b}, {p}, {skeleton.NUM_JOINTS}) "
                         f"for a history of shape {tuple(np.shape(history))}, got {tuple(v.shape)}")
    bad = ~np.isfinite(h).all(-1) & v
    if bad.any():
        w, t, j = (int(i) for i in np.argwhere(bad)[0])
        raise ValueError(f"history has NaN/inf at a valid joint: window {w}, frame {t}, joint {j} "
                         f"({skeleton.JOINT_NAMES[j]}); {int(bad.sum())} in all; mark them False in valid")
    empty = ~v.any(-1)
    if empty.any():
        w, t = (int(i) for i in np.argwhere(empty)[0])
        raise ValueError(f"frame {t} of window {w} has no valid joint (valid is all False there); "
                         "a frame needs at least one tracked joint")
    hip_ok = v[..., skeleton.ROOT] | (v[..., skeleton.LEFT_HIP] & v[..., skeleton.RIGHT_HIP])
    lost = ~hip_ok.any(-1)
    if lost.any():
        raise ValueError(f"window {int(np.argmax(lost))}: the hip cannot be placed in any frame (the hip, and the left "
                         "or right hip joint, missing in every frame)")
    return np.asarray(fill_missing(h, v))


def check_history(history: Any, past_len: int, valid: Any = None) -> np.ndarray:
    """Validate a history and return it as ``(B, past_len, 17, 3)`` float32.

    With ``valid`` (``(past_len, 17)`` or ``(B, past_len, 17)`` booleans,
    ``False`` where a joint is missing) the missing joints are completed first
    (:func:`fill_history`) and the completed history is checked and returned.

    Raises:
      ValueError: not an array of numbers, wrong rank/shape, joint count other
        than 17, frame count other than ``past_len``, empty batch, NaN/inf,
        or values that look like millimetres/centimetres; with ``valid``, also
        the errors of :func:`fill_history`.
    """
    try:
        h = np.asarray(history, dtype=np.float32)
    except (TypeError, ValueError) as e:
        raise ValueError(f"history must be an array of numbers: {e}") from None
    if h.ndim == 3:
        h = h[None]
    if h.ndim != 4 or h.shape[-1] != 3:
        raise ValueError(
            f"history must have shape ({past_len}, 17, 3) or (B, {past_len}, 17, 3) "
            f"(frames, joints, xyz), got {tuple(np.shape(history))}"
        )
    if h.shape[2] != skeleton.NUM_JOINTS:
        raise ValueError(
            f"history has {h.shape[2]} joints per frame, expected {skeleton.NUM_JOINTS} "
            "(the Human3.6M order of jaxfollow.skeleton)"
        )
    if h.shape[1] != past_len:
        raise ValueError(f"history has {h.shape[1]} frames, the model observes {past_len} (0.1 s apart)")
    if h.shape[0] == 0:
        raise ValueError("history batch is empty")
    if valid is not None:
        h = fill_history(h, valid)
    bad = ~np.isfinite(h)
    if bad.any():
        raise ValueError(f"history contains {int(bad.sum())} NaN/inf values (in windows {np.unique(np.nonzero(bad)[0]).tolist()[:10]})")
    amax = float(np.abs(h).max())
    if amax > _MAX_ABS_M:
        raise ValueError(f"history has coordinates up to {amax:.1f}: this looks like millimetres; pass metres")
    bone = float(np.median(skeleton.bone_lengths(h)))
    if bone > _MAX_MEDIAN_BONE_M:
        raise ValueError(f"history has a median bone length of {bone:.2f}: this looks like millimetres or centimetres; pass metres")
    return h


@dataclasses.dataclass(eq=False)
class Predictor:
    """A motion predictor ready to run: task, inference variables, preprocessor, config.

    Build it with :func:`load_predictor`.  Attributes: ``task`` (the model's
    Task), ``variables`` (``task.inference_params`` of the trained state),
    ``preprocess`` (the :class:`~jaxfollow.training.preprocess.Preprocessor`
    the model was trained with), ``config``, ``path`` (the checkpoint
    directory, ``None`` when randomly initialised), ``step`` (training step of
    the weights), ``which`` (``"best"``, ``"latest"`` or ``"random"``),
    ``options`` (:func:`predictor_options`); :attr:`inference_variables`
    (the same weights in the layout :meth:`predict` runs).
    """

    task: Any
    variables: Any
    preprocess: Any
    config: dict
    path: Path | None = None
    step: int | None = None
    which: str = "random"
    options: dict = dataclasses.field(default_factory=lambda: dict(PREDICTOR_DEFAULTS))
    _compiled: dict = dataclasses.field(default_factory=dict, repr=False)
    _default_key: Any = dataclasses.field(default=None, repr=False)
    _inference_variables: Any = dataclasses.field(default=None, repr=False)

    @property
    def inference_variables(self) -> Any:
        """:attr:`variables` in the task's inference layout (``task.inference_layout``, e.g. the
        transformer layer stacks split per layer) when ``options["per_layer_weights"]``, else
        :attr:`variables` itself.  Either is valid for :meth:`joints_fn`; this one is the faster
        (built once, on first use; a second copy of the weights)."""
        if self._inference_variables is None:
            layout = getattr(self.task, "inference_layout", None)
            use = layout is not None and self.options.get("per_layer_weights", True)
            self._inference_variables = layout(self.variables) if use else self.variables
        return self._inference_variables

    @property
    def params(self) -> Any:
        """The model parameters (``variables["params"]``)."""
        return self.variables["params"]

    @property
    def batch_stats(self) -> Any:
        """Batch-norm statistics (``variables["batch_stats"]``, ``{}`` when absent)."""
        return self.variables.get("batch_stats", {})

    @property
    def norm_stats(self) -> Any:
        """The preprocessor's normalisation statistics."""
        return self.preprocess.norm

    @property
    def past_len(self) -> int:
        return int(self.preprocess.past)

    @property
    def future_len(self) -> int:
        return int(self.preprocess.future)

    @property
    def max_samples(self) -> int | None:
        """Samples the model can draw per history (1: deterministic; ``None``: no limit)."""
        return getattr(self.task, "max_samples", 1)

    def joints_fn(self, variables, history: jax.Array, key: jax.Array | None = None, n_samples: int = 1) -> jax.Array:
        """The traceable map ``variables, history (B, P, 17, 3) world m -> joints (B, N, F, 17, 3) world m``.

        Pure and jit-able: model frame and normalisation (the run's
        preprocessor), the Task's ``infer`` (``N = n_samples``, static; ``key``
        draws the samples, default ``PRNGKey(0)``), back to the world frame.
        It does no input checks (see :func:`check_history`).  Call it inside
        your own ``jax.jit`` (e.g. a control step, thesis §2.3.2.6: prediction
        and planning in one compiled call) with ``variables=predictor.variables``
        passed as an *argument*: closed over, the weights would become
        constants of the compiled program (slow to compile, held twice).
        ``predictor.inference_variables`` (the per-layer layout) runs faster at
        small batch than ``predictor.variables``; both give the same numbers.
        """
        key = jax.random.PRNGKey(0) if key is None else key
        b = self.preprocess.to_model(history)
        traj_n, pose_n = self.task.infer(variables, b.traj_past, b.pose_past, key, n_samples)
        return self.preprocess.to_world(traj_n, pose_n, b)

    def compiled(self, shape: tuple[int, ...], n_samples: int = 1):
        """``(variables, history, key) -> joints (B, N, F, 17, 3)``, :meth:`joints_fn` compiled ahead of time
        (``jax.jit(...).lower(...).compile()``) for one history shape and N, for :attr:`inference_variables`
        (pass those); cached on this predictor."""
        shape = tuple(int(s) for s in shape)
        cache_key = (shape, int(n_samples))
        fn = self._compiled.get(cache_key)
        if fn is None:
            spec = jax.ShapeDtypeStruct(shape, jnp.float32)
            jitted = jax.jit(self.joints_fn, static_argnums=3)
            fn = jitted.lower(self.inference_variables, spec, jax.random.PRNGKey(0), int(n_samples)).compile()
            self._compiled[cache_key] = fn
        return fn

    def predict(self, history, n_samples: int | None = None, key: jax.Array | None = None, valid: Any = None) -> Any:
        """World history ``(P, 17, 3)`` / ``(B, P, 17, 3)`` m -> ``Prediction``.

        ``n_samples=None``: ``.joints (B, F, 17, 3)``, ``.trajectory (B, F, 3)``,
        ``.pose (B, F, 16, 3)``; ``n_samples=k``: ``(B, k, F, 17, 3)``,
        ``(B, k, F, 3)``, ``(B, k, F, 16, 3)``, drawn with ``key`` (default
        ``PRNGKey(0)``).  A thin wrapper: one check of the history on the host,
        one call of the compiled :meth:`joints_fn` (:meth:`compiled`), one
        copy of the joints back to numpy.  ``valid`` (``(P, 17)`` or ``(B, P, 17)``
        booleans, ``False`` at a joint the tracker lost; NaN allowed there) has
        the missing joints completed on the host before the model
        (:func:`fill_history`); ``None`` runs exactly what it did without.

        Raises:
          ValueError: a bad history or mask (:func:`check_history`), or ``n_samples``
            above the model's :attr:`max_samples`.
        """
        from jaxfollow.training.task import check_n_samples

        n = check_n_samples(n_samples, self.max_samples, f"model {self.config.get('model', {}).get('name', '?')!r}")
        h = check_history(history, self.past_len, valid)
        if key is None:  # made once: a new PRNGKey per call is a dispatched op on the host's critical path
            if self._default_key is None:
                self._default_key = jax.random.PRNGKey(0)
            key = self._default_key
        fn = self.compiled(h.shape, n)
        joints = np.asarray(fn(self.inference_variables, h, key))
        if n_samples is None:
            joints = joints[:, 0]
        return _prediction_cls().from_joints(joints)

    __call__ = predict


def load_predictor(path: str | Path | None = None, *, config: Mapping | str | Path | None = None,
                   random_init: bool = False, seed: int = 0, which: str | None = None, task: Any = None,
                   options: Mapping | None = None) -> Predictor:
    """Load a trained predictor from a run directory, or build an untrained one.

    Args:
      path: a shipped model's name (``"stpotr-small"``, ``"dmmgan-small"``: :mod:`jaxfollow.shipped`) or a
        run directory written by ``models.train`` (``config.yaml``,
        ``preprocess.json`` — or ``norm_stats.json`` of older runs —,
        ``best/`` and ``checkpoints/``).
      config: with ``random_init=True``: a config dict or YAML path.
      random_init: build fresh random weights (``seed``) with the config's
        model frame and identity normalisation — for benchmarks and tests, predictions are meaningless.
        The shapes come from ``jax.eval_shape`` of the Task's init and the values from
        :func:`random_variables` (numpy): nothing is compiled, not the model's own initialisers.
      which: ``"best"`` (best-by-validation) or ``"latest"``; default best if
        present, else latest.
      task: a Task to use instead of ``models.build_task(config)``.
      options: inference options over the config's ``predictor`` section
        (:func:`predictor_options`, e.g. ``{"compile_cache_dir": "~/.cache/jaxfollow"}``).
    Raises:
      ValueError: missing directory, not a checkpoint directory, missing or
        corrupt config / preprocessor / checkpoint, a preprocessor that
        disagrees with the config.
    """
    if random_init:
        if config is None:
            raise ValueError("load_predictor(random_init=True) needs config= (a dict or a YAML path)")
        if isinstance(config, (str, Path)):
            from jaxfollow.training.config import load_config

            cfg = load_config(config)
        else:
            from jaxfollow.training.config import with_defaults

            cfg = with_defaults(dict(config))
        if task is None:
            from jaxfollow.models import build_task

            task = build_task(cfg)
        opts = predictor_options(cfg, options)
        use_compile_cache(opts["compile_cache_dir"])
        from jaxfollow.models.runs import example_batch

        abstract = jax.eval_shape(lambda k: task.inference_params(task.init(k, example_batch(cfg))), jax.random.PRNGKey(seed))
        variables = random_variables(abstract, seed)
        from jaxfollow.training.preprocess import Preprocessor

        return Predictor(task, variables, Preprocessor.identity(cfg), cfg, None, 0, "random", opts)

    if path is None:
        raise ValueError("load_predictor needs a checkpoint directory path (or random_init=True with config=)")
    from jaxfollow.models.runs import load_run

    run = load_run(path, which, task)
    opts = predictor_options(run.config, options)
    use_compile_cache(opts["compile_cache_dir"])
    return Predictor(run.task, run.variables, run.preprocess, run.config, run.path, run.step, run.which, opts)


def predict(history, model: Predictor | str | Path | None = None, n_samples: int | None = None,
            key: jax.Array | None = None, valid: Any = None) -> Any:
    """Predict 2 s of motion from 0.5 s of observed joints.

    Args:
      history: ``(5, 17, 3)`` or ``(B, 5, 17, 3)`` world joints, metres, 10 Hz.
      model: a :class:`Predictor` or a checkpoint directory (loaded each call;
        load once with :func:`load_predictor` to reuse the compiled function),
        or any object with ``predict(history)`` (e.g. a baseline).
      n_samples: ``None`` for one prediction per history; ``k`` for ``k``
        samples on a new axis 1 (a deterministic model allows ``k = 1`` only).
      key: PRNG key of the samples (default ``PRNGKey(0)``).
      valid: ``(5, 17)`` or ``(B, 5, 17)`` booleans, ``False`` where the body
        tracker lost a joint (NaN allowed in ``history`` there and only there);
        the missing joints are completed before the model by one rule
        (:func:`jaxfollow.data.tracker.fill_missing`, the rule training's
        ``train.augment.missing`` uses).  ``None``: every joint is valid.
    Returns:
      ``Prediction`` with ``.joints (B, 20, 17, 3)`` world frame,
      ``.trajectory (B, 20, 3)`` world hip path, ``.pose (B, 20, 16, 3)``
      hip-relative joints (numpy, metres); with ``n_samples=k``
      ``(B, k, 20, 17, 3)``, ``(B, k, 20, 3)``, ``(B, k, 20, 16, 3)``.
    Raises:
      ValueError: no model, a bad history or mask, or ``n_samples`` above the model's maximum.
    """
    if model is None:
        raise ValueError("predict needs model= (a predictor from load_predictor, or a checkpoint directory)")
    if not isinstance(model, Predictor):
        if hasattr(model, "predict") and not isinstance(model, (str, Path)):
            if valid is not None:
                history = fill_history(history, valid)
            if n_samples is None:
                return model.predict(history)  # e.g. a baseline predictor
            return model.predict(history, n_samples=n_samples, key=key)
        model = load_predictor(model)
    return model.predict(history, n_samples=n_samples, key=key, valid=valid)
