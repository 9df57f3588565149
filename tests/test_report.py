"""report.html: one self-contained page per results folder, checked as HTML and in a real browser.

The browser is Debian's Chromium, driven by Playwright; `.ci/run` installs it. Without it the browser tests
are skipped, except under CI (the environment variable CI set), where a missing browser fails them.
"""

import json
import os
import shutil
from html.parser import HTMLParser
from pathlib import Path

import pytest
from conftest import ROOT

from softstart import htmlreport
from softstart.cli import main

COMMITTED = sorted(p.parent for p in (ROOT / "results").rglob(htmlreport.REPORT))
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
LAUNCH = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
          "--disable-component-update", "--disable-sync"]
SCREENSHOT = ROOT / "docs" / "report_paper.png"


class _Page(HTMLParser):
    """Tags, open elements, links and images of a page; ``problems`` lists what is not well formed."""

    VOID = {"meta", "img", "br", "hr", "link", "input"}

    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.stack, self.problems, self.urls, self.images, self.ids, self.text = [], [], [], [], {}, []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        for k in ("src", "href"):
            if k in a:
                self.urls.append(a[k])
        if tag == "img":
            self.images.append(a)
        if "id" in a:
            self.ids[a["id"]] = len(self.text)
        if tag not in self.VOID:
            self.stack.append(tag)

    def handle_endtag(self, tag):
        if not self.stack or self.stack[-1] != tag:
            self.problems.append(f"</{tag}> closes {self.stack[-1] if self.stack else 'nothing'}")
        else:
            self.stack.pop()

    def handle_data(self, data):
        self.text.append(data)


def parsed(path: Path) -> _Page:
    page = _Page()
    page.feed(path.read_text(encoding="utf-8"))
    page.close()
    return page


def test_every_committed_results_folder_has_its_report():
    folders = {p.parent for name in htmlreport.SUMMARY_FILES for p in (ROOT / "results").rglob(name)}
    assert folders and folders == set(COMMITTED)


@pytest.mark.parametrize("folder", COMMITTED, ids=[str(p.relative_to(ROOT / "results")) for p in COMMITTED])
def test_report_is_well_formed_self_contained_and_regenerates(folder):
    """Well formed, no external URL (figures inline, links to the files beside it), every figure the summary
    names inline with its name, and rebuilt from the folder's files byte for byte."""
    page = parsed(folder / htmlreport.REPORT)
    assert not page.problems and not page.stack, page.problems
    for url in page.urls:
        assert url.startswith("data:image/png;base64,") or ("://" not in url and not url.startswith("//")
                                                            and (folder / url).exists()), url
    _, summary = htmlreport.summary_of(folder)
    named = htmlreport._figure_names(folder, summary)
    captions = " ".join(page.text)
    assert len(page.images) == len(named) and all(name in captions for name in named)
    assert htmlreport.render(folder) == (folder / htmlreport.REPORT).read_text(encoding="utf-8")
    assert (folder / htmlreport.REPORT).stat().st_size < 3_000_000


def test_run_report_opens_with_the_summary_numbers():
    """The before/after table comes first and holds summary.json's numbers, as the page prints them."""
    folder = ROOT / "results" / "paper"
    s = json.loads((folder / "summary.json").read_text())
    page = parsed(folder / htmlreport.REPORT)
    text = page.text
    first_table = text[page.ids["before-after"]:page.ids["laws"]]
    cells = [t.strip() for t in first_table if t.strip()]
    for block in (s["baseline"], s["optimal"], s["exports"]["profile_table_st"]):
        row = [htmlreport._f(block["overload"][n]) for n in htmlreport.LOADS]
        assert any(cells[i:i + 3] == row for i in range(len(cells))), (row, cells)
    assert page.ids["answer"] <= page.ids["before-after"] < min(v for k, v in page.ids.items()
                                                               if k not in ("answer", "before-after"))


def test_report_command_rebuilds_a_folder_and_refuses_others(tmp_path, capsys):
    copy = tmp_path / "paper"
    shutil.copytree(ROOT / "results" / "paper_fit" / "fit", copy)
    (copy / htmlreport.REPORT).unlink()
    assert main(["report", str(copy)]) == 0
    assert (copy / htmlreport.REPORT).read_bytes() == (ROOT / "results" / "paper_fit" / "fit" /
                                                       htmlreport.REPORT).read_bytes()
    capsys.readouterr()
    other = ROOT / "tests" / "bad_problems" / "report_not_a_result"  # a summary.json softstart did not write
    for bad in (other, tmp_path / "missing"):
        assert main(["report", str(bad)]) == 2
        err = capsys.readouterr().err.splitlines()
        assert len(err) == 1 and err[0].startswith(f"softstart: error: {bad}: (folder): expected a softstart")
    assert not (other / htmlreport.REPORT).exists()


def test_result_report_is_the_written_page(paper, tmp_path):
    r = paper.simulate("abrupt")
    text = r.report()
    r.write(tmp_path / "sim")
    assert text == (tmp_path / "sim" / htmlreport.REPORT).read_text(encoding="utf-8")
    assert "<h2 id=\"answer\">Overloads</h2>" in text


def test_hoisting_class_of_an_overload():
    v = 0.62
    assert htmlreport.hoisting_class(1.0, v) == "HC1"
    assert htmlreport.hoisting_class(1.05 + 0.17 * v + 1e-9, v) == "HC2"
    assert htmlreport.hoisting_class(5.0, v) == "above HC4"


@pytest.fixture(scope="module")
def browser():
    if not CHROMIUM:
        if os.environ.get("CI"):
            pytest.fail("CI: Chromium is missing (.ci/run installs Debian's chromium)")
        pytest.skip("no Chromium on this machine (apt-get install chromium)")
    from playwright.sync_api import sync_playwright
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=LAUNCH)
        yield b
        b.close()


def _open(browser, folder: Path, width: int = 1200):
    page = browser.new_page(viewport={"width": width, "height": 900})
    errors = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.on("request", lambda r: errors.append(f"request {r.url}") if not r.url.startswith(("file:", "data:"))
            else None)
    page.goto((folder / htmlreport.REPORT).as_uri(), wait_until="load")
    return page, errors


#: the default suite opens one committed page of each kind (and the slack run's, whose page has the phases); the
#: rest in the slow set (suite budget)
IN_CHROMIUM = ("paper", "slack_start", "paper/pareto", "paper_feedback/tune", "paper_fit/fit", "paper_robust/map",
               "paper_robust/robust", "slack_start/compare")


def _page_case(folder: Path):
    name = str(folder.relative_to(ROOT / "results"))
    return pytest.param(folder, id=name, marks=() if name in IN_CHROMIUM else pytest.mark.slow)


@pytest.mark.parametrize("folder", [_page_case(p) for p in COMMITTED])
def test_report_in_chromium(browser, folder):
    """Loads with no console error and no request off the page, every image decoded with a size."""
    page, errors = _open(browser, folder)
    sizes = page.evaluate("Array.from(document.images).map(i => [i.complete, i.naturalWidth, i.naturalHeight])")
    page.close()
    assert not errors, errors
    assert sizes and all(ok and w > 0 and h > 0 for ok, w, h in sizes), sizes


def test_run_report_in_chromium_shows_the_summary_first(browser, tmp_path):
    """The first table on the page is the before/after table, with summary.json's numbers; a screenshot."""
    folder = ROOT / "results" / "paper"
    s = json.loads((folder / "summary.json").read_text())
    page, errors = _open(browser, folder)
    rows = page.evaluate("Array.from(document.querySelector('table').rows).map(r => Array.from(r.cells)"
                         ".map(c => c.innerText.trim()))")
    page.screenshot(path=str(tmp_path / "report.png"))
    page.close()
    assert not errors
    assert rows[0][0].startswith("start")
    want = [htmlreport._f(s["optimal"]["overload"][n]) for n in htmlreport.LOADS]
    assert any(r[1:4] == want and r[0].startswith("optimal") for r in rows), rows
    assert (tmp_path / "report.png").stat().st_size > 10_000
