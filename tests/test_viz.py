"""jaxfollow.viz: motion and follow plots side by side, built without pyplot and without touching the backend."""

import subprocess
import sys

import numpy as np
import pytest

from jaxfollow import viz

PNG = b"\x89PNG\r\n\x1a\n"


def test_import_and_plotting_keep_the_backend_and_skip_pyplot(tmp_path):
    code = f"""
import sys, matplotlib
matplotlib.use("svg")
from jaxfollow import viz
fig = viz.plot_horizon_curves({{"a": {{0.5: 1.0, 1.0: 2.0}}}})
fig.savefig({str(tmp_path / "h.png")!r})
assert matplotlib.get_backend() == "svg", matplotlib.get_backend()
assert "matplotlib.pyplot" not in sys.modules, "pyplot imported"
"""
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "h.png").read_bytes()[:8] == PNG


def test_motion_and_follow_plots_side_by_side(tmp_path):
    import jaxfollow.viz.follow as vf

    assert viz.follow is vf
    assert viz.plot_windows is viz.motion.plot_windows
    t = np.linspace(0, 2, 11)
    person = np.stack([t, 0 * t, 0 * t], 1)
    robot = person + [1.5, 0.0, 0.0]
    rolls = {name: {"robot": robot[None], "person": person[None], "valid": np.ones((1, 10), bool)} for name in "ab"}
    path = vf.plot_rollouts(rolls, str(tmp_path / "sub" / "r.png"), suptitle="t")
    assert open(path, "rb").read(8) == PNG
    with pytest.raises(ValueError, match="no rollouts"):
        vf.plot_rollouts({}, str(tmp_path / "x.png"))
    from PIL import Image

    many = {f"s{i}": rolls["a"] for i in range(14)}
    for cap, rows in ((12, 4), (None, 5)):  # 3 columns of 3.2 x 3.0 inch panels at 110 dpi: the first 12, or all 14
        with Image.open(vf.plot_rollouts(many, str(tmp_path / f"m{cap}.png"), max_panels=cap)) as im:
            assert im.size == (round(3 * 3.2 * 110), round(rows * 3.0 * 110))
    with pytest.raises(ValueError, match="robot and person"):
        vf.plot_episode(None, robot[:, :2], person)


def test_horizon_pair_has_two_titled_panels():
    fig = viz.plot_horizon_pair({"a": {0.5: 1.0}}, {"a": {0.5: 2.0}}, title="cmu")
    assert [ax.get_title() for ax in fig.axes] == ["cmu: pose", "cmu: trajectory"]
