"""The results viewer in a real browser: headless Chromium driven by Selenium opens the page
`blocks view` writes for a small `simulate` folder (an M5 pair with advice, 72 dev episodes) and
checks its paging, filters, search, sorting and a row's detail against figures computed here from
episodes.jsonl itself.

    view_browser_test.py BLOCKS_BINARY [--data DIR]            the test (ctest: View.Browser)
    view_browser_test.py BLOCKS_BINARY --screenshot FOLDER OUT [--detail]  a screenshot of FOLDER's viewer
                                                           (--detail: its first row opened)

Exit 77 (ctest: skipped) with the reason when Chromium, its driver or Selenium is missing, unless
BLOCKS_REQUIRE_BROWSER=1 (then exit 1)."""

import argparse
import json
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile

SKIP = 77


def data_dir():
    """The corpus as the other tests find it: $BLOCKS_DATA, SOURCE/data, SOURCE/../shared/data/bisk2016."""
    if os.environ.get("BLOCKS_DATA"):
        return os.environ["BLOCKS_DATA"]
    source = pathlib.Path(os.environ.get("BLOCKS_SOURCE_DIR", pathlib.Path(__file__).resolve().parents[2]))
    for d in (source / "data", source.parent / "shared" / "data" / "bisk2016"):
        if (d / "trainset_blank.json.gz").exists():
            return str(d)
    return ""


def missing_browser():
    """What is missing to drive Chromium, or None."""
    try:
        import selenium  # noqa: F401
    except ImportError:
        return "python3-selenium is not installed"
    if not (shutil.which("chromium") or os.path.exists("/usr/bin/chromium")):
        return "chromium is not installed"
    if not (shutil.which("chromedriver") or os.path.exists("/usr/bin/chromedriver")):
        return "chromium-driver is not installed"
    return None


def browser(width=1400, height=1000):
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    options = webdriver.ChromeOptions()
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--hide-scrollbars",
              f"--window-size={width},{height}", "--allow-file-access-from-files"):
        options.add_argument(a)
    options.binary_location = shutil.which("chromium") or "/usr/bin/chromium"
    return webdriver.Chrome(service=Service(shutil.which("chromedriver") or "/usr/bin/chromedriver"), options=options)


def run(binary, *args):
    r = subprocess.run([binary, *map(str, args)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    if r.returncode != 0:
        raise AssertionError(f"blocks {' '.join(map(str, args))} exited {r.returncode}:\n{r.stdout}")
    return r.stdout


def models(binary, data):
    """A small M5 pair (advice models), trained once per build of the program into the temporary folder."""
    stamp = int(os.stat(binary).st_mtime)
    d = pathlib.Path(tempfile.gettempdir()) / f"blocks_fixture_browser_m5_{stamp}"
    if (d / "m5" / "target.blkm").exists():
        return d / "m5"
    tmp = pathlib.Path(f"{d}.tmp.{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    run(binary, "train", "grounding", "--kind", "restrictive", "--steps", "3000", "--coordinate-scale", "200", "--out", tmp,
        "--eval-points", "1000")
    run(binary, "train", "advice", "--protocol", "M5", "--epochs", "1", "--grounding", tmp / "restrictive.blkm", "--out",
        tmp / "m5", "--data", data)
    try:
        tmp.rename(d)
    except OSError:
        shutil.rmtree(tmp, ignore_errors=True)  # another run got there first
    return d / "m5"


class Page:
    def __init__(self, driver, folder):
        from selenium.webdriver.common.by import By
        from selenium.webdriver.support.ui import Select
        self.d, self.By, self.Select = driver, By, Select
        driver.get((pathlib.Path(folder).resolve() / "index.html").as_uri())
        self.wait(lambda: self.rows() or self.text("shown"))

    def el(self, id_):
        return self.d.find_element(self.By.ID, id_)

    def text(self, id_):
        return self.el(id_).text

    def wait(self, condition, seconds=10):
        from selenium.webdriver.support.ui import WebDriverWait
        return WebDriverWait(self.d, seconds).until(lambda _: condition())

    def rows(self):
        return self.d.find_elements(self.By.CSS_SELECTOR, "#body tr")

    def shown(self):
        return int(self.text("shown-count"))

    def select(self, id_, value):
        self.Select(self.el(id_)).select_by_value(value)

    def type(self, id_, text):
        e = self.el(id_)
        e.clear()
        e.send_keys(text)

    def reset(self):
        self.el("reset").click()

    def page_info(self):
        return self.d.find_element(self.By.CSS_SELECTOR, "#pager-top .info").text

    def click_pager(self, which):
        self.d.find_element(self.By.CSS_SELECTOR, f"#pager-top button.{which}").click()

    def column(self, index):
        """The cells of column `index` (0-based) of the rows shown on this page."""
        return [r.find_elements(self.By.TAG_NAME, "td")[index].text for r in self.rows()]


def check(condition, message):
    if not condition:
        raise AssertionError(message)


def expected_rows(folder):
    """Each episode's figures as the page should show them, from episodes.jsonl (not the viewer's data)."""
    out = []
    for line in (pathlib.Path(folder) / "episodes.jsonl").read_text().splitlines():
        r = json.loads(line)
        advice = [a["text"] for q in ("source", "target") for a in r[q]["advice"]]
        out.append({"index": r["index"], "instruction": r["instruction"], "advice": advice,
                    "search": " ".join([r["name"], r["instruction"], *advice]).lower(),
                    "source": r["model_error"]["source"], "target": r["model_error"]["target"],
                    "placement": r["physics"]["placement_error_vs_gold"], "fallen": r["physics"]["fallen"],
                    "success": r["physics"]["success"], "right_block": r["physics"]["right_block"]})
    return out


def test(binary, data):
    work = pathlib.Path(tempfile.mkdtemp(prefix="blocks_view_browser_"))
    try:
        folder = work / "sim"
        run(binary, "simulate", "--models", models(binary, data), "--split", "dev", "--protocol", "M5", "--shard", "0/5",
            "--images", "--jobs", "2", "--out", folder, "--data", data)
        run(binary, "view", folder)
        rows = expected_rows(folder)
        n = len(rows)
        check(n == 72, f"{n} episodes, expected 360 / 5")
        d = browser()
        try:
            p = Page(d, folder)
            # Paging: 50 a page.
            check(p.shown() == n, f"shown {p.shown()} of {n}")
            check(len(p.rows()) == 50, f"first page has {len(p.rows())} rows")
            check("page 1 of 2" in p.page_info(), p.page_info())
            p.click_pager("next")
            check(len(p.rows()) == n - 50, f"second page has {len(p.rows())} rows")
            check("page 2 of 2" in p.page_info() and "rows 51–72" in p.page_info(), p.page_info())
            p.click_pager("prev")
            check(len(p.rows()) == 50, "back on the first page")
            # Thumbnails are lazily loaded images inside the folder.
            img = p.rows()[0].find_element(p.By.CSS_SELECTOR, "td.thumb img")
            check(img.get_attribute("loading") == "lazy", "thumbnails load lazily")
            check(p.wait(lambda: d.execute_script("return arguments[0].complete && arguments[0].naturalWidth", img)) == 200,
                  "the first thumbnail is 200 px wide")
            # Advised or not.
            advised = sum(1 for r in rows if r["advice"])
            check(0 < advised < n, f"the test folder needs advised and unadvised episodes ({advised} of {n})")
            p.select("advised", "yes")
            check(p.shown() == advised, f"advised: {p.shown()} shown, {advised} expected")
            p.select("advised", "no")
            check(p.shown() == n - advised, f"not advised: {p.shown()} shown, {n - advised} expected")
            p.reset()
            # Error above a threshold, of one error or of any.
            for which, key in (("source_error", "source"), ("target_error", "target"), ("placement_error", "placement")):
                p.select("error-of", which)
                p.type("min-error", "3")
                want = sum(1 for r in rows if r[key] >= 3)
                check(p.shown() == want, f"{which} >= 3: {p.shown()} shown, {want} expected")
            p.select("error-of", "any")
            want = sum(1 for r in rows if max(r["source"], r["target"], r["placement"]) >= 3)
            check(p.shown() == want, f"any error >= 3: {p.shown()} shown, {want} expected")
            # Combined with advice: both hold.
            p.select("advised", "yes")
            want = sum(1 for r in rows if r["advice"] and max(r["source"], r["target"], r["placement"]) >= 3)
            check(p.shown() == want, f"advised and any error >= 3: {p.shown()} shown, {want} expected")
            p.reset()
            check(p.shown() == n, "reset shows every row")
            # Fallen.
            p.select("physics", "fallen")
            want = sum(1 for r in rows if r["fallen"] > 0)
            check(p.shown() == want, f"fallen: {p.shown()} shown, {want} expected")
            p.reset()
            # Success (the gold block at rest within 1 block length of the gold target), failure, the wrong block.
            for value, want in (("yes", sum(1 for r in rows if r["success"])), ("no", sum(1 for r in rows if not r["success"])),
                                ("wrong-block", sum(1 for r in rows if not r["right_block"]))):
                p.select("success", value)
                check(p.shown() == want, f"success {value}: {p.shown()} shown, {want} expected")
            check(d.find_element(p.By.ID, "card-success").is_displayed(), "the success card is shown")
            p.reset()
            # Search: a word of an instruction, one of the advice, two words at once.
            word = max(rows[3]["instruction"].lower().split(), key=len).strip(".,")
            p.type("search", word)
            want = sum(1 for r in rows if word in r["search"])
            check(p.shown() == want and want > 0, f"search '{word}': {p.shown()} shown, {want} expected")
            check(d.find_elements(p.By.CSS_SELECTOR, "#body mark"), "the words found are marked")
            advice_word = next(w for r in rows for a in r["advice"] for w in a.lower().split() if w in ("left", "right"))
            p.type("search", advice_word + " target")
            want = sum(1 for r in rows if advice_word in r["search"] and "target" in r["search"])
            check(p.shown() == want and want > 0, f"search '{advice_word} target': {p.shown()} shown, {want} expected")
            p.type("search", "zzzz-no-such-word")
            check(p.shown() == 0 and not p.rows(), "a search that matches nothing shows no row")
            p.reset()
            # Sorting: an error column, largest first on the first click, smallest first on the second.
            header = lambda: d.find_element(p.By.CSS_SELECTOR, "#head th[data-sort=source_error]")
            header().click()
            header().click()
            column = [float(v) for v in p.column(2)]
            check(column == sorted(column), f"source errors sorted up: {column[:5]}")
            check(abs(column[0] - min(r["source"] for r in rows)) < 0.006, f"the smallest source error first: {column[0]}")
            header().click()
            column = [float(v) for v in p.column(2)]
            check(column == sorted(column, reverse=True), f"source errors sorted down: {column[:5]}")
            check(abs(column[0] - max(r["source"] for r in rows)) < 0.006, f"the largest source error first: {column[0]}")
            # A row opens its sheet and its record.
            first = max(rows, key=lambda r: r["source"])
            p.rows()[0].click()
            p.wait(lambda: p.el("detail").is_displayed())
            sheet = d.find_element(p.By.CSS_SELECTOR, "#detail-body img.sheet")
            check(p.wait(lambda: d.execute_script("return arguments[0].complete && arguments[0].naturalWidth", sheet)) > 500,
                  "the full sheet opens")
            p.wait(lambda: p.text("detail-record").startswith("{"))
            record = json.loads(p.text("detail-record"))
            check(record["index"] == first["index"], f"the record of the row clicked: {record['index']} vs {first['index']}")
            p.el("detail-close").click()
            check(not p.el("detail").is_displayed(), "the detail closes")
            # An episode folder whose instruction is markup: shown as text, never run; its animation opens.
            hostile = '<img src="x" id="injected" onerror="document.title=\'pwned\'">'
            scene, episode = work / "scene.json", work / "episode"
            run(binary, "scene", "export", "--split", "dev", "--index", "0", "--out", scene, "--data", data)
            run(binary, "episode", "--models", models(binary, data), "--scene", scene, "--instruction", hostile, "--animate",
                "--out", episode)
            run(binary, "view", episode)
            p = Page(d, episode)
            check(not d.find_elements(p.By.ID, "injected") and d.title != "pwned", "markup in an instruction is not run")
            check(hostile in p.rows()[0].text, "the instruction is shown as text")
            p.rows()[0].click()
            p.wait(lambda: p.el("detail").is_displayed())
            anim = p.el("detail-animation")
            check(p.wait(lambda: d.execute_script("return arguments[0].complete && arguments[0].naturalWidth", anim)) > 0,
                  "the animation opens")
            check(not d.find_elements(p.By.ID, "injected"), "nor in the detail")
        finally:
            d.quit()
        print(f"viewer in Chromium: {n} episodes, paging, advice / error / fallen / success filters, search, sorting, a row's "
              "record, escaping and an episode's animation checked")
    finally:
        shutil.rmtree(work, ignore_errors=True)


def screenshot(folder, out, detail=False):
    d = browser(1400, 1000)
    try:
        p = Page(d, folder)
        if detail:  # the first row opened: its sheet, animation and record
            p.rows()[0].click()
            p.wait(lambda: p.el("detail").is_displayed())
        d.execute_script("document.body.style.zoom = '1'")
        height = d.execute_script("return Math.min(document.body.scrollHeight, 1500)")
        d.set_window_size(1400, height)
        # Lazy thumbnails load only in view: wait for those.
        Page.wait(type("P", (), {"d": d})(), lambda: d.execute_script(
            "return Array.from(document.images).every(i => i.complete || i.getBoundingClientRect().top > innerHeight)"), 30)
        tmp = f"{out}.tmp.{os.getpid()}.png"
        d.save_screenshot(tmp)
        os.replace(tmp, out)
    finally:
        d.quit()
    print(f"wrote {out}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("binary")
    ap.add_argument("--data", default=data_dir())
    ap.add_argument("--screenshot", nargs=2, metavar=("FOLDER", "OUT"))
    ap.add_argument("--detail", action="store_true", help="with --screenshot: the first row opened")
    a = ap.parse_args()
    why = missing_browser()
    if why:
        if os.environ.get("BLOCKS_REQUIRE_BROWSER") == "1":
            print(f"error: the viewer's browser test needs Chromium and Selenium: {why} "
                  "(apt-get install chromium chromium-driver python3-selenium)", file=sys.stderr)
            return 1
        print(f"skipped: {why} (apt-get install chromium chromium-driver python3-selenium; "
              "-DBLOCKS_REQUIRE_BROWSER=ON makes this a failure)")
        return SKIP
    if a.screenshot:
        screenshot(*a.screenshot, detail=a.detail)
        return 0
    if not a.data:
        print("error: the corpus was not found (--data DIR or BLOCKS_DATA)", file=sys.stderr)
        return 1
    test(a.binary, a.data)
    return 0


if __name__ == "__main__":
    sys.exit(main())
