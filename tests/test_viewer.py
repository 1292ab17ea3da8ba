import re
import shutil
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("plotly", reason="the viz extra: pip install 'evade3d[viz]'")

from evade3d.cli import main  # noqa: E402
from evade3d.config import CylinderConfig, ScenarioConfig, SphereConfig  # noqa: E402
from evade3d.results import write_episode  # noqa: E402
from evade3d.sim import simulate  # noqa: E402
from evade3d.viewer.page import build_figure  # noqa: E402
from evade3d.viewer.run import RunDirError, read_run  # noqa: E402

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--enable-unsafe-swiftshader",  # software WebGL for the 3D scene
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--hide-scrollbars",
    "--window-size=1400,800",
    "--virtual-time-budget=10000",
)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    sc = ScenarioConfig(
        name="viewer",
        max_time=60.0,
        obstacles=[
            CylinderConfig(shape="cylinder", center=(40.0, 200.0, 50.0), radius=15.0,
                           height=100.0, velocity=(-2.0, -1.0, 0.0)),
            SphereConfig(shape="sphere", center=(-30.0, 150.0, 10.0), radius=12.0),
        ],
    )  # fmt: skip
    ep = simulate(sc, seed=1)
    assert ep.steps > 10 and len(ep.points)
    out = tmp_path_factory.mktemp("run")
    write_episode(ep, out)
    return out


@pytest.fixture(scope="module")
def page(run_dir):
    assert main(["view", str(run_dir)]) == 0
    return run_dir / "view.html"


def test_read_run_round_trips_the_episode_files(run_dir):
    run = read_run(run_dir)
    assert run.steps == run.summary["steps"]
    assert run.positions.shape == (run.steps + 1, 3)
    assert set(np.unique(run.points_step)) <= set(range(run.steps))
    with pytest.raises(RunDirError, match="missing trajectory.csv"):
        bad = run_dir.parent / "not-a-run"
        bad.mkdir(exist_ok=True)
        (bad / "scenario.toml").write_text((run_dir / "scenario.toml").read_text())
        read_run(bad)


def test_frames_show_the_state_at_each_step(run_dir):
    run = read_run(run_dir)
    fig = build_figure(run)
    assert [f.name for f in fig.frames] == [str(k) for k in range(run.steps + 1)]
    cyl = run.scenario.obstacles[0]
    k = 7
    frame = fig.frames[k]
    mesh, path, pts, arrow, cone = frame.data[:5]
    t = run.time[k]
    # the moving cylinder's mesh is centred at center + velocity·t (scene x east, y north)
    centre = np.asarray(cyl.center) + np.asarray(cyl.velocity) * t
    assert np.mean(mesh.x) == pytest.approx(centre[1])
    assert np.mean(mesh.y) == pytest.approx(centre[0])
    assert len(path.x) == k + 1
    assert len(pts.x) == np.count_nonzero(run.points_step == k)
    tip = run.positions[k] + run.commands[k] * run.scenario.dt
    assert (arrow.x[1], arrow.y[1], arrow.z[1]) == pytest.approx((tip[1], tip[0], tip[2]))
    assert (cone.x[0], cone.y[0]) == pytest.approx((tip[1], tip[0]))
    assert "end" in fig.frames[-1].layout.title.text


def test_a_run_that_sensed_nothing_has_frames_without_points(tmp_path):
    ep = simulate(ScenarioConfig(name="open-water", max_time=20.0, obstacles=[]), seed=0)
    write_episode(ep, tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        run = read_run(tmp_path)
        fig = build_figure(run)
    assert run.points.shape == (0, 3)
    assert len(fig.frames) == ep.steps + 1
    assert all(len(f.data[1].x) == 0 for f in fig.frames)  # no obstacle traces: points second


def test_page_is_self_contained(page):
    html = page.read_text(encoding="utf-8")
    assert len(html) > 1_000_000  # plotly.js inline
    # no script or stylesheet fetched from elsewhere (plotly.js mentions its CDN in strings)
    assert not re.search(r"<script[^>]*\bsrc=", html)
    assert not re.search(r"<link[^>]*\bhref=", html)
    assert "evade3dShowFrame" in html


def test_view_without_plotly_exits_2_naming_the_extra(run_dir, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "plotly", None)
    monkeypatch.delitem(sys.modules, "evade3d.viewer.page", raising=False)
    assert main(["view", str(run_dir), "--out", str(run_dir / "x.html")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "evade3d[viz]" in err[0]
    assert not (run_dir / "x.html").exists()


def test_view_of_a_missing_folder_exits_2(tmp_path, capsys):
    assert main(["view", str(tmp_path / "nothing")]) == 2
    assert "not a folder" in capsys.readouterr().err


def _screenshot(page: Path, frame: str, out: Path) -> np.ndarray:
    from matplotlib.image import imread

    with tempfile.TemporaryDirectory() as profile:
        subprocess.run(
            [CHROMIUM, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", f"--screenshot={out}",
             f"{page.resolve().as_uri()}#frame={frame}"],
            check=True, capture_output=True, timeout=180,
        )  # fmt: skip
    return imread(out)[..., :3]


@pytest.mark.skipif(
    CHROMIUM is None,
    reason="headless Chromium not found (Debian: apt-get install chromium; .ci/run installs it)",
)
def test_page_renders_in_headless_chromium_and_the_frame_moves_the_scene(page, tmp_path):
    first = _screenshot(page, "0", tmp_path / "first.png")
    last = _screenshot(page, "end", tmp_path / "last.png")
    assert first.shape == last.shape == (800, 1400, 3)
    for img in (first, last):
        ink = np.any(img < 0.9, axis=-1)  # not white
        assert ink.mean() > 0.05, "blank page"
        assert len(np.unique((img * 255).astype(np.uint8).reshape(-1, 3), axis=0)) > 50
        scene = ink[100:600, :750]  # the 3D scene (WebGL) draws its axes and obstacles
        assert scene.mean() > 0.05, "3D scene not drawn"
    changed = np.any(np.abs(first - last) > 0.1, axis=-1)
    assert changed[100:600, :750].mean() > 0.002, "the 3D scene did not change"
    assert changed[:, 800:].mean() > 0.002, "the top and side views did not change"
