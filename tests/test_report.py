"""`seamgen report`: one self-contained HTML page of a checked door_inner run. From the file:
nothing external, the sections and the key numbers are on the page, the per-sample values
behind the plots agree with metrics.json, training curves and the comparison with other runs
of the same cell, bad input. In a real headless Chromium (selenium; those tests skip without
chromium and chromedriver): every plot draws, no console error, no network request, the 3D
view shows something (pixel variance of its screenshot; the same screenshot with the WebGL
canvas hidden is blank and fails the threshold)."""

from __future__ import annotations

import io
import json
import re
import shutil
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import run_cli

CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")
WINDOW = (1400, 1000)
VARIANCE_MIN = 200.0  # grey-level variance inside the 3D scene: blank 0, door_inner ~2800
LOAD_TIMEOUT_S = 60.0


def fmt(v: float, digits: int = 3) -> str:
    """A metrics.json number as the page writes it (trailing zeros dropped)."""
    return f"{v:.{digits}f}".rstrip("0").rstrip(".")


@pytest.fixture(scope="module")
def door(door_run):
    return door_run


@pytest.fixture(scope="module")
def report(door, tmp_path_factory):
    """The report of the shared checked run, written with --out (the run stays untouched)."""
    out = tmp_path_factory.mktemp("report") / "door_report.html"
    t0 = time.perf_counter()
    code, so, se = run_cli(["report", door, "--out", out])
    wall = time.perf_counter() - t0
    assert code == 0, se
    assert so.strip() == str(out)
    return out, wall


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    """Headless Chromium; the tests that use it skip without chromium and chromedriver (the
    plain-HTML tests run all the same)."""
    missing = [str(p) for p in (CHROMIUM, CHROMEDRIVER) if not p.exists()]
    if missing:
        pytest.skip(f"{' and '.join(missing)} not installed (CI installs Debian chromium + chromium-driver)")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = str(CHROMIUM)
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
              "--disable-background-networking", "--disable-component-update", "--no-first-run",
              "--enable-unsafe-swiftshader",  # software WebGL for the 3D view (no GPU)
              f"--window-size={WINDOW[0]},{WINDOW[1]}",
              f"--user-data-dir={tmp_path_factory.mktemp('chromium-profile')}"):
        opts.add_argument(a)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    # an explicit driver path: selenium-manager is never run (no network)
    driver = webdriver.Chrome(service=Service(str(CHROMEDRIVER)), options=opts)
    yield driver
    driver.quit()


def open_report(driver, path: Path, n_plots: int) -> list[dict]:
    """Load the page and wait until plotly has drawn every figure; returns the console log."""
    from selenium.webdriver.support.ui import WebDriverWait

    driver.get(path.resolve().as_uri())
    WebDriverWait(driver, LOAD_TIMEOUT_S).until(lambda d: d.execute_script(
        "return document.querySelectorAll('.js-plotly-plot').length >= arguments[0]"
        " && document.querySelectorAll('.main-svg').length >= 2 * arguments[0]"
        " && document.querySelectorAll('#view3d canvas').length > 0", n_plots))
    return driver.get_log("browser")


def view_variance(driver) -> float:
    """Grey-level variance of the 3D view's screenshot inside the scene, clear of the legend
    (top left), title and colour bar (right), which are SVG and stay when WebGL draws nothing."""
    from PIL import Image

    png = driver.find_element("id", "view3d").screenshot_as_png
    g = np.asarray(Image.open(io.BytesIO(png)).convert("L"), float)
    h, w = g.shape
    return float(g[int(0.5 * h):int(0.95 * h), int(0.25 * w):int(0.85 * w)].var())


def page_text(driver) -> str:
    return driver.execute_script("return document.body.innerText")


def markup(path: Path) -> str:
    """The page without its scripts (plotly.js, the figures' data) and style sheet."""
    return re.sub(r"<(script|style)\b.*?</\1>", " ", path.read_text(encoding="utf-8"), flags=re.S | re.I)


def html_text(path: Path) -> str:
    """The page's text without a browser: tags as spaces, entities decoded, each run of
    white space one space."""
    from html import unescape

    return re.sub(r"\s+", " ", unescape(re.sub(r"<[^>]+>", " ", markup(path))))


# -- the file ---------------------------------------------------------------------------
def test_report_is_one_offline_file(report, door):
    out, wall = report
    text = out.read_text(encoding="utf-8")
    from seamgen.report.figures import plotly_js

    head = plotly_js()[:200]
    assert text.count(head) == 1  # plotly.js embedded once
    assert not re.search(r"<script[^>]+src=", text)  # no external script
    assert not re.search(r"<link[^>]+href=['\"]https?:", text)
    assert not re.search(r"\b(src|href)\s*=\s*['\"]?(https?:)?//", markup(out))  # nothing to fetch
    assert out.stat().st_size < 8e6, out.stat().st_size  # plotly.js 4.8 MB + data
    assert not (door / "report.html").exists()  # --out: the run folder is not written
    for div in ("view3d", "along-seam", "clearance-time", "joints"):
        assert f'id="{div}"' in text
    assert 'id="training"' not in text  # a planner run did not train
    print(f"report {out.stat().st_size / 1e6:.2f} MB in {wall:.1f} s")


def test_series_agree_with_metrics(door):
    """What the plots show is what `seamgen check` measured: per-sample tracking and axis
    maxima equal metrics.json's, the sampled clearance minimum is at most the check's
    resolution below its certified minimum and close to it."""
    from seamgen.check import CUTOFF_M
    from seamgen.runfolder import load_workcell as load_run_cell
    from seamgen.collision.scene import CollisionScene
    from seamgen.motion.trajectory import Trajectory
    from seamgen.report.data import MAX_CLEARANCE_SAMPLES, sample_series

    m = json.loads((door / "metrics.json").read_text())
    wc = load_run_cell(door)
    with np.load(door / "trajectory.npz") as z:
        traj = Trajectory.from_arrays(z)
    s = sample_series(wc, traj, CollisionScene(wc.chain, wc.body, wc.cell.tool, cutoff=CUTOFF_M))
    g = traj.gun
    assert np.isfinite(s.tracking_mm[g]).all() and np.isnan(s.tracking_mm[~g]).all()
    assert round(float(np.nanmax(s.tracking_mm)), 4) == m["tracking_error_mm"]["max"]
    assert round(float(np.nanmax(s.axis_deg)), 4) == m["axis_error_deg"]["max"]
    assert abs(np.nanmean(s.speed_mm_s[g]) - 100.0) < 1.0  # the process speed
    assert len(s.clear_idx) == min(len(traj.t), MAX_CLEARANCE_SAMPLES)
    res = wc.cell.motion.check_resolution_mm
    assert m["min_clearance_mm"] - res - 1e-6 <= s.clearance_mm.min() <= m["min_clearance_mm"] + 2.0
    assert s.nozzle_clearance_mm.min() > 0


def test_decimate_keeps_the_shape():
    import trimesh

    from seamgen.report.data import decimate

    sphere = trimesh.creation.icosphere(subdivisions=5, radius=100.0)  # 20480 faces
    V, F = decimate(sphere.vertices, sphere.faces, 3000)
    assert 1000 < len(F) <= 3000
    assert F.max() < len(V)
    assert np.all((F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 0] != F[:, 2]))
    r = np.linalg.norm(V, axis=1)
    assert r.min() > 90 and r.max() <= 100 + 1e-9
    small = trimesh.creation.box()
    V2, F2 = decimate(small.vertices, small.faces, 3000)
    assert len(F2) == len(small.faces)  # under the budget: unchanged


def test_report_shows_the_key_numbers(report, door):
    """The key numbers, every gate and every seam are in the page's text."""
    out, _ = report
    m = json.loads((door / "metrics.json").read_text())
    text = html_text(out)
    assert f"cycle time {fmt(m['cycle_time_s'])} s" in text
    assert f"min clearance {fmt(m['min_clearance_mm'])} mm" in text
    assert f"{fmt(m['tracking_error_mm']['max'], 4)} mm (mean/p95/max)" in text
    for gate, ok in m["gates"].items():
        assert re.search(rf"{gate}\s+{'pass' if ok else 'FAIL'}", text), gate
    assert "all quality gates pass" in text
    for s in m["seams"]:
        assert s["id"] in text
    for heading in ("Quality gates", "3D view", "Along the seams", "Clearance over time", "Joints",
                    "Other runs of this cell", "Programs", "Inputs"):
        assert f" {heading} " in text, heading


# -- in the browser ---------------------------------------------------------------------
def test_report_renders_in_chromium(report, door, browser):
    out, _ = report
    log = open_report(browser, out, n_plots=4)
    severe = [e for e in log if e.get("level") == "SEVERE"]
    assert not severe, severe
    remote = browser.execute_script(
        "return performance.getEntriesByType('resource').map(e => e.name)"
        ".filter(n => !n.startsWith('file:') && !n.startsWith('data:') && !n.startsWith('blob:'))")
    assert remote == []  # works offline: nothing fetched
    # the 3D view draws (WebGL takes a moment after the DOM is there)
    deadline, var = time.monotonic() + LOAD_TIMEOUT_S, 0.0
    while time.monotonic() < deadline:
        var = view_variance(browser)
        if var > VARIANCE_MIN:
            break
        time.sleep(0.5)
    assert var > VARIANCE_MIN, var
    assert "all quality gates pass" in page_text(browser)  # the page's text is drawn
    # the test can fail: the same view with its WebGL canvas hidden is blank
    browser.execute_script("document.querySelectorAll('#view3d .gl-container, #view3d canvas')"
                           ".forEach(e => e.style.visibility = 'hidden')")
    time.sleep(0.3)
    blank = view_variance(browser)
    assert blank < VARIANCE_MIN < var, (blank, var)


@pytest.fixture(scope="module")
def ppo_report(door, tmp_path_factory):
    """A 'ppo' run next to a 'search' run of the same cell (same body and seam sha256) and a
    run of another cell, with an exported csv program and a (made-up, failed) verify.json;
    returns (the ppo run, its report page, the program's export.json)."""
    runs = tmp_path_factory.mktemp("siblings") / "runs"
    search, ppo, other = runs / "a-search", runs / "b-ppo", runs / "c-other"
    for d in (search, ppo, other):
        shutil.copytree(door, d, ignore=shutil.ignore_patterns("programs", "report.html"))
    m = json.loads((ppo / "metrics.json").read_text())
    m["planner"] = "ppo"
    m["train"] = {"timesteps": 4096, "wall_s": 12.5, "steps_per_s": 327.7, "best_step": 2048,
                  "best_eval": {"return": 230.0, "tracking_mean_mm": 0.01, "min_clearance_mm": 18.0},
                  "curve": [[0, 200.0, 0.02, 17.0], [2048, 230.0, 0.01, 18.0], [4096, 228.0, 0.012, 18.1]],
                  "eval_terms": [[0, {"alive": 241.0, "distance": -3.0}], [2048, {"alive": 241.0, "distance": -1.0}],
                                 [4096, {"alive": 241.0, "distance": -1.5}]]}
    (ppo / "metrics.json").write_text(json.dumps(m))
    text = (other / "cell.yaml").read_text()
    (other / "cell.yaml").write_text(re.sub(r"(seams:\n- file: .*\n  sha256: )\w+", r"\g<1>" + "0" * 64, text))
    from conftest import export_to

    program = export_to(ppo, "csv")
    export = json.loads((program / "export.json").read_text())
    (program / "verify.json").write_text(json.dumps({
        "format": "csv", "ok": False, "gates": {"tracking": True, "clearance": False},
        "metrics": {"tracking_error_mm": {"mean": 0.05, "p95": 0.1, "max": 0.1883}, "min_clearance_mm": 9.5},
        "n_violations": 1, "violations": [{"message": "t 1.000-1.100 s: gun - body 9.5 mm apart"}]}))
    code, so, se = run_cli(["report", ppo])
    assert code == 0, se
    page = ppo / "report.html"
    assert so.strip() == str(page)
    return ppo, page, export


def test_training_and_comparison(ppo_report):
    """The report of the ppo run shows the training curves and budget, lists the search run,
    not the other cell, in the comparison table, and the exported program (LIN points per
    metre from export.json) with its verify.json."""
    _, page, export = ppo_report
    assert 'id="training"' in page.read_text(encoding="utf-8")
    text = html_text(page)
    assert "Training curves" in text
    assert "Training budget" in text and "4 096" in text and "12.5 s" in text
    table = text[text.index("Other runs of this cell"):text.index("Programs")]
    assert "a-search" in table and "b-ppo (this)" in table and "c-other" not in table
    programs = text[text.index("Programs"):text.index("Inputs")]
    assert f"{export['lin_points']} ({export['points_per_m']:.1f} /m" in programs
    assert f"{export['seal_lin_points']} ({export['seal_points_per_m']:.1f} /m)" in programs
    assert "verify: programs/csv" in programs and "0.1883 mm" in programs
    assert "gun - body 9.5 mm apart" in programs and re.search(r"clearance\s+FAIL", programs)


def test_training_curves_render_in_chromium(ppo_report, browser):
    _, page, _ = ppo_report
    log = open_report(browser, page, n_plots=5)
    assert not [e for e in log if e.get("level") == "SEVERE"]
    assert browser.execute_script("return document.querySelectorAll('#training .main-svg').length") > 0


def test_bad_input(door, tmp_path, capsys):
    code, so, se = run_cli(["report", tmp_path / "missing"], capsys)
    assert code == 2 and "run folder not found" in se and "Traceback" not in se
    # an unchecked run: the plan's untimed trajectory, no check results
    run = tmp_path / "unchecked"
    run.mkdir()
    shutil.copy(door / "cell.yaml", run / "cell.yaml")
    m = json.loads((door / "metrics.json").read_text())
    m = {k: v for k, v in m.items() if k != "check"} | {"cycle_time_s": None}
    (run / "metrics.json").write_text(json.dumps(m))
    with np.load(door / "trajectory.npz") as z:
        np.savez(run / "trajectory.npz", **{k[5:]: z[k] for k in z.files if k.startswith("path_")})
    code, so, se = run_cli(["report", run], capsys)
    assert code == 2, se
    assert "seamgen check" in se and len(se.strip().splitlines()) == 1
    assert not (run / "report.html").exists()
