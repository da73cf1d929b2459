"""The report renders in a real headless browser: tables parsed, every image decoded."""

from __future__ import annotations

import io
import json
import re

import numpy as np
import pytest
from matplotlib.image import imread
from report_helpers import TRUTH, first_number, html_tables, run_chromium

from rollid.report import FIGURE_KEYS, PAPER_FIGURES, write_report

# Written into the DOM once every image has loaded (or failed), so --dump-dom shows it.
PROBE = """<script>
window.addEventListener('load', function () {
  var out = document.createElement('pre');
  out.id = 'probe';
  out.textContent = JSON.stringify(Array.prototype.map.call(document.images, function (i) {
    return [i.alt, i.complete, i.naturalWidth, i.naturalHeight];
  }));
  document.body.appendChild(out);
});
</script>"""


@pytest.fixture(scope="module")
def rendered(ident_ref, chromium, tmp_path_factory):
    out = tmp_path_factory.mktemp("browser")
    paths = write_report(ident_ref, out / "report", truth=TRUTH, reference_figures=PAPER_FIGURES)
    page = paths["index.html"]
    # The probe goes into a copy: the report itself carries no script.
    probe = page.with_name("probe.html")
    probe.write_text(page.read_text("utf-8").replace("</body>", PROBE + "</body>"), "utf-8")
    shot = out / "shot.png"
    res = run_chromium(chromium, out, page.as_uri(), f"--screenshot={shot}",
                       "--window-size=1280,2000", "--hide-scrollbars")
    assert shot.exists(), res.stderr[-2000:]
    dom = run_chromium(chromium, out, probe.as_uri(), "--dump-dom",
                       "--virtual-time-budget=10000")
    assert dom.returncode == 0, dom.stderr[-2000:]
    return paths, shot, dom.stdout


def test_every_image_decodes_at_its_png_size(rendered) -> None:
    paths, _, dom = rendered
    m = re.search(r'<pre id="probe">(.*?)</pre>', dom, re.S)
    assert m, "probe did not run: page did not finish loading"
    images = json.loads(m.group(1).replace("&quot;", '"'))
    assert [i[0] for i in images] == list(FIGURE_KEYS)
    for alt, complete, width, height in images:
        png = imread(io.BytesIO(paths[alt].read_bytes()), format="png")
        assert complete and (height, width) == png.shape[:2], (alt, width, height)


def test_browser_parsed_the_tables(ident_ref, rendered) -> None:
    _, _, dom = rendered
    tabs = html_tables(dom)
    assert {"models", "errors", "record", "channels"} <= set(tabs)
    rows = {r[0]: r[1:] for r in tabs["models"][1:]}
    assert first_number(rows["k1 [1/s²]"][0]) == pytest.approx(ident_ref["rls"].model.k1)
    assert first_number(rows["k2 [1/s]"][1]) == pytest.approx(ident_ref["smo"].model.k2)
    assert first_number(rows["k1 [1/s²]"][2]) == pytest.approx(TRUTH.k1)
    assert len(tabs["errors"]) == 5


def test_screenshot_is_not_blank(rendered) -> None:
    _, shot, _ = rendered
    img = imread(str(shot))[..., :3]
    assert img.shape[:2] == (2000, 1280)
    dark = (img.mean(axis=2) < 0.5).mean()
    # Text and table borders, but mostly a white page: both bounds catch a broken render.
    assert 0.005 < dark < 0.5
    # Table header shading (#f0f2f5) is visible: the inline style sheet was applied.
    shade = np.all(np.abs(img - np.array([0xF0, 0xF2, 0xF5]) / 255) < 0.01, axis=2).mean()
    assert shade > 0.005


# Page width, each image's drawn width and each table box's overflow, at an 800 px window.
FIT_PROBE = """<script>
window.addEventListener('load', function () {
  var out = document.createElement('pre');
  out.id = 'fit';
  var boxes = Array.prototype.map.call(document.querySelectorAll('div.scroll'), function (d) {
    return [d.firstChild.id, d.clientWidth, d.scrollWidth,
            getComputedStyle(d).overflowX];
  });
  var imgs = Array.prototype.map.call(document.images, function (i) {
    return [i.alt, i.clientWidth, i.naturalWidth];
  });
  out.textContent = JSON.stringify({page: document.documentElement.scrollWidth,
                                    view: window.innerWidth, boxes: boxes, imgs: imgs});
  document.body.appendChild(out);
});
</script>"""


def test_readable_from_800_px(chromium, tmp_path) -> None:
    """At 800 px the page does not run off the side: figures scale to the column, a wide
    table scrolls inside its own box (nothing clipped), and an invalid method's online
    estimate is greyed, never the headline."""
    from report_helpers import make_identification

    ident = make_identification(reference=True, rls_valid=False, duration=30.0)
    paths = write_report(ident, tmp_path / "report", reference_figures=PAPER_FIGURES)
    page = paths["index.html"]
    text = page.read_text("utf-8")
    probe = page.with_name("fit.html")
    probe.write_text(text.replace("</body>", FIT_PROBE + "</body>"), "utf-8")
    dom = run_chromium(chromium, tmp_path, probe.as_uri(), "--dump-dom",
                       "--window-size=800,2000", "--virtual-time-budget=10000")
    assert dom.returncode == 0, dom.stderr[-2000:]
    m = re.search(r'<pre id="fit">(.*?)</pre>', dom.stdout, re.S)
    assert m, "probe did not run"
    fit = json.loads(m.group(1).replace("&quot;", '"'))
    assert fit["page"] <= fit["view"] <= 800
    for alt, drawn, natural in fit["imgs"]:
        assert 0 < drawn < natural and drawn <= 800, alt      # scaled down, not cropped
    boxes = {b[0]: b for b in fit["boxes"]}
    assert {"models", "errors"} <= set(boxes)
    for _, client, scroll, overflow in boxes.values():
        assert client <= 800 and (scroll <= client or overflow == "auto")
    assert boxes["errors"][2] > boxes["errors"][1]             # it is wide: it scrolls
    # the invalid RLS online row is marked, the headline names the roll angle used
    assert re.search(r'<tr class="invalid"><td class="l">RLS \(method 1\)</td>', text)
    assert '<ul id="headline">' in text
    shot = tmp_path / "shot800.png"
    run_chromium(chromium, tmp_path, page.as_uri(), f"--screenshot={shot}",
                 "--window-size=800,2000", "--hide-scrollbars")
    img = imread(str(shot))[..., :3]
    assert img.shape[:2] == (2000, 800)
    assert 0.005 < (img.mean(axis=2) < 0.5).mean() < 0.5
