"""The docs are generated from the code or run as tests, so they cannot drift."""

import importlib.util
import re
import runpy
from pathlib import Path

import numpy as np
import pytest

from evade3d import docs

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
REGENERATE = "run `python -m evade3d.docs` and commit docs/"


def _blocks(page: Path) -> list[tuple[str, str]]:
    """(heading, code) of every ```python block of a Markdown page."""
    out, heading = [], ""
    for part in re.split(r"^(## .*)$", page.read_text(encoding="utf-8"), flags=re.M):
        if part.startswith("## "):
            heading = part[3:].strip()
            continue
        out += [(heading, code) for code in re.findall(r"```python\n(.*?)```", part, re.S)]
    return out


API_BLOCKS = _blocks(DOCS / "api.md")


@pytest.fixture
def in_a_checkout(tmp_path, monkeypatch):
    """A working folder with scenarios/ as in the repository, so examples write here."""
    (tmp_path / "scenarios").symlink_to(ROOT / "scenarios")
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_every_config_key_is_documented():
    assert docs.undocumented_keys() == [], "add these keys to evade3d.docs.FIELD_DOCS"


@pytest.mark.parametrize("page", sorted(docs.PAGES))
def test_generated_page_is_up_to_date(page):
    committed = (DOCS / page).read_text(encoding="utf-8")
    assert committed == docs.PAGES[page](), f"docs/{page} is out of date: {REGENERATE}"


def test_check_mode_reports_a_stale_page(tmp_path, capsys):
    assert docs.main(["--dir", str(tmp_path)]) == 0
    assert docs.main(["--check", "--dir", str(tmp_path)]) == 0
    (tmp_path / "cli.md").write_text("stale\n", encoding="utf-8")
    assert docs.main(["--check", "--dir", str(tmp_path)]) == 1
    assert "cli.md" in capsys.readouterr().err


def test_scenario_reference_lists_every_key_with_its_default():
    text = docs.scenario_reference()
    assert "| `max_speed` | float | m/s | `12.75` | > 0.0 |" in text
    assert "| `horizontal_fov_deg` | float | deg | `180.0` | > 0.0, <= 360.0 |" in text
    assert '## [[obstacles]] shape = "cylinder"' in text


def test_api_page_has_an_example_per_entry_point():
    headings = [h for h, _ in API_BLOCKS]
    assert len(headings) == len(set(headings)) >= 10


@pytest.mark.parametrize("code", [c for _, c in API_BLOCKS], ids=[h for h, _ in API_BLOCKS])
def test_api_example_runs(code, in_a_checkout):
    exec(compile(code, "docs/api.md", "exec"), {"__name__": "__docs__"})


@pytest.mark.parametrize("script", ["own_loop.py", "gym_rollout.py"])
def test_example_script_runs(script, in_a_checkout, capsys):
    runpy.run_path(str(ROOT / "examples" / script), run_name="__main__")
    assert capsys.readouterr().out.startswith("t = ")


def test_ros2_node_frame_helpers_without_ros():
    spec = importlib.util.spec_from_file_location("ros2_node", ROOT / "examples" / "ros2_node.py")
    node = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(node)  # imports no ROS module at import time
    # ENU (east, north, up) -> NED (north, east, down)
    np.testing.assert_array_equal(node.enu_to_ned([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0])
    np.testing.assert_array_equal(node.ned_to_enu(node.enu_to_ned([1.0, 2.0, 3.0])), [1, 2, 3])
    # base_link yawed 90° (facing north in ENU), at 10 m depth: a point 5 m forward in FLU
    quat = [0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4)]
    ned = node.cloud_to_ned([[5.0, 0.0, 0.0]], [100.0, 0.0, -10.0], quat)
    np.testing.assert_allclose(ned, [[5.0, 100.0, 10.0]], atol=1e-12)


@pytest.mark.parametrize("page", ["README.md", "BENCHMARKS.md", "docs/evaluation.md"])
def test_no_heading_of_a_page_appears_twice(page):
    # twice a results edit pasted the old text after the new (dbfe2d8, 0829ca5)
    headings = re.findall(r"^#{1,3} .*$", (ROOT / page).read_text(encoding="utf-8"), flags=re.M)
    repeated = {h for h in headings if headings.count(h) > 1}
    assert not repeated, repeated
