"""The labeller's report, opened in a real headless browser (Debian's chromium)."""

from __future__ import annotations

import re
import shutil
import subprocess

import cv2
import numpy as np
import pytest

from pipeline.paths import TaskPaths
from tests.conftest import TASK

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def _screenshot(html_path, png_path, tmp_path) -> np.ndarray:
    subprocess.run(
        [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         f"--user-data-dir={tmp_path / 'chromium-profile'}", "--window-size=1200,1600",
         f"--screenshot={png_path}", html_path.as_uri()],
        check=True, capture_output=True, timeout=120,
    )
    image = cv2.imread(str(png_path))
    assert image is not None, "chromium wrote no screenshot"
    return image


@pytest.mark.sim
@pytest.mark.skipif(CHROMIUM is None, reason="needs Debian's chromium (make test installs it)")
def test_report_shows_every_mode_with_pictures_and_actions(built, tmp_path, outcome):
    paths = TaskPaths(built.root, TASK)
    shutil.copy(built.root / "labels.yaml", tmp_path / "labels.yaml")
    root = tmp_path / "root"
    shutil.copytree(built.root / "datasets", root / "datasets")
    (root / "labels").mkdir()
    shutil.copy(tmp_path / "labels.yaml", root / "labels" / f"{TASK}.yaml")
    (root / "params.yaml").write_text((built.root / "params.yaml").read_text())
    out = tmp_path / "report.html"
    assert outcome("report", TASK, "--root", root, "--out", out, "--examples", "6") == 0
    text = out.read_text()
    for key in ("success", "outside-below-rim", "inside-above-rim"):
        section = re.search(rf'<section id="mode-{key}">(.*?)</section>', text, re.S)
        assert section, key
        assert len(re.findall(r'<img [^>]*src="data:image/png;base64,', section.group(1))) >= 6
    assert "push towards the centre of the container" in text and "regrasp and place" in text
    assert "src=\"http" not in text  # self-contained
    image = _screenshot(out, tmp_path / "report.png", tmp_path)
    assert image.shape[:2] == (1600, 1200)
    # The pictures rendered: the container's blue and the judged object's orange are on screen.
    b, g, r = (image[..., i].astype(int) for i in range(3))
    assert ((b > 150) & (r < 100) & (g < 160)).sum() > 500, "no container blue in the screenshot"
    assert ((r > 200) & (g > 100) & (g < 180) & (b < 60)).sum() > 200, "no orange object in the screenshot"
    assert paths.modes_dir.exists()
