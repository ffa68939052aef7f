"""ONNX export (jaxfollow.export): the shipped STPOTR through `jaxfollow export` gives predict()'s joints in
onnxruntime at any batch, with lost joints completed by the same rule; clear errors for sampling models and
files that are not ours."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("jax2onnx")
pytest.importorskip("onnxruntime")

import jaxfollow  # noqa: E402
from jaxfollow import export  # noqa: E402
from jaxfollow.benchmarks.latency_cases import history  # noqa: E402


@pytest.fixture(scope="module")
def shipped():
    return jaxfollow.load_predictor("stpotr-small")


@pytest.fixture(scope="module")
def onnx_file(tmp_path_factory):
    from jaxfollow.cli import main

    path = tmp_path_factory.mktemp("onnx") / "stpotr-small.onnx"
    assert main(["export", "stpotr-small", "--out", str(path)]) == 0
    return path


def test_exported_model_gives_predict_joints_at_any_batch(shipped, onnx_file):
    import jax.numpy as jnp

    # the converter's plugins replace jnp.cumsum with one that refuses a positional axis; export puts it back
    np.testing.assert_array_equal(jnp.cumsum(jnp.ones((2, 3)), 1), [[1, 2, 3], [1, 2, 3]])
    p = export.load_onnx(onnx_file, threads=1)
    assert (p.past_len, p.future_len) == (shipped.past_len, shipped.future_len)
    assert p.meta["model"] == "stpotr" and p.meta["step"] == shipped.step
    for b in (1, 3):  # the batch axis of the graph is free
        h = history(b, p.past_len, seed=b)
        got, want = p.predict(h), shipped.predict(h)
        assert got.joints.shape == (b, 20, 17, 3)
        np.testing.assert_allclose(got.joints, want.joints, atol=1e-4)
        np.testing.assert_allclose(got.trajectory, want.trajectory, atol=1e-4)
    one = p.predict(history(1, p.past_len)[0], n_samples=1)  # an unbatched history, a samples axis of 1
    assert one.joints.shape == (1, 1, 20, 17, 3)
    with pytest.raises(ValueError, match="one prediction"):
        p.predict(history(1, p.past_len), n_samples=2)


def test_export_command_check_prints_the_gap(tmp_path, capsys):
    from jaxfollow.cli import main

    assert main(["export", "stpotr-small", "--out", str(tmp_path / "m.onnx"), "--check"]) == 0
    line = [x for x in capsys.readouterr().out.splitlines() if x.startswith("largest difference")][0]
    assert float(line.split(": ")[1].split(" m")[0]) < 1e-4
    assert main(["export", "no-such-model", "--out", str(tmp_path / "n.onnx")]) == 2  # an error, no traceback
    assert not (tmp_path / "n.onnx").exists()


def test_running_a_file_needs_onnxruntime_only(onnx_file, shipped, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "jax2onnx", None)  # a robot with onnxruntime and no converter
    assert export.load_onnx(onnx_file).predict(history(1, 5)).joints.shape == (1, 20, 17, 3)
    with pytest.raises(ValueError, match="jax2onnx not installed"):
        export.export_onnx(shipped, onnx_file.parent / "again.onnx")


def test_load_model_picks_the_runtime_by_file(onnx_file):
    assert isinstance(export.load_model(onnx_file), export.OnnxPredictor)
    assert isinstance(export.load_model("stpotr-small"), jaxfollow.predictor.Predictor)


def test_lost_joints_are_completed_as_predict_does(shipped, onnx_file):
    p = export.load_onnx(onnx_file)
    h = history(2, p.past_len, seed=7)
    valid = np.ones(h.shape[:3], bool)
    valid[0, 2:, 13] = False  # a wrist lost for three frames
    h[0, 2:, 13] = np.nan
    np.testing.assert_allclose(p.predict(h, valid=valid).joints, shipped.predict(h, valid=valid).joints, atol=1e-4)
    with pytest.raises(ValueError):  # NaN where the mask says the joint was seen
        p.predict(h)


def test_predict_command_runs_an_onnx_file(onnx_file, tmp_path):
    from jaxfollow.cli import main

    clip = tmp_path / "walk.npz"
    walk = history(1, 12, seed=3)[0]
    np.savez(clip, joints=walk, fps=10)
    out = tmp_path / "pred.npz"
    assert main(["predict", str(clip), "--model", str(onnx_file), "--out", str(out)]) == 0
    want = jaxfollow.load_predictor("stpotr-small").predict(walk[-5:]).joints[0]
    np.testing.assert_allclose(np.load(out)["joints"], want, atol=1e-4)


def test_sampling_models_and_foreign_files_are_refused(tmp_path, onnx_file):
    import onnx
    from onnx import helper, TensorProto

    class Sampler:  # what export_onnx reads of a sampling predictor
        max_samples = 10
        config = {"model": {"name": "dmmgan"}}

    with pytest.raises(ValueError, match="draws samples"):
        export.export_onnx(Sampler(), tmp_path / "x.onnx")
    with pytest.raises(ValueError, match="does not exist"):
        export.load_onnx(tmp_path / "missing.onnx")
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"not a graph")
    with pytest.raises(ValueError, match="not a readable ONNX model"):
        export.load_onnx(junk)
    x = helper.make_tensor_value_info("history", TensorProto.FLOAT, [1])
    y = helper.make_tensor_value_info("joints", TensorProto.FLOAT, [1])
    g = helper.make_graph([helper.make_node("Identity", ["history"], ["joints"])], "g", [x], [y])
    plain = tmp_path / "plain.onnx"
    onnx.save(helper.make_model(g, opset_imports=[helper.make_opsetid("", 17)]), plain)
    with pytest.raises(ValueError, match="not written by jaxfollow"):
        export.load_onnx(plain)
