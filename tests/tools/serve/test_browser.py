"""A whole advice session in a real browser: headless Chromium driven by Selenium (Debian's chromium,
chromium-driver, python3-selenium) on `blocks serve` over loopback. The corpus's instruction, advice
read as it is typed (its region, the ignored word), advice refused with its reason, go (the move's
animation loaded), a second move on the same board; then the session's JSONL is checked against
what the page showed, and the sessions page lists the session with its figures.

    /usr/bin/python3 tests/tools/serve/test_browser.py --blocks build/tools/blocks --models DIR --work DIR
        [--require-browser] [--screenshot docs/serve_session.png] [--sessions-screenshot docs/serve_sessions.png]
Exit 0: passed; 77: skipped (no Chromium, driver or Selenium, and --require-browser not given); else failed.
"""
import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import time

p = argparse.ArgumentParser()
p.add_argument("--blocks", required=True)
p.add_argument("--models", required=True)
p.add_argument("--work", required=True)
p.add_argument("--data", default=os.environ.get("BLOCKS_DATA", ""))
p.add_argument("--require-browser", action="store_true")
p.add_argument("--screenshot")
p.add_argument("--sessions-screenshot")
p.add_argument("--split", default="dev")
p.add_argument("--index", type=int, default=5)
p.add_argument("--advice", default="the target is in the lower left zork")
args = p.parse_args()

missing = []
try:
    from selenium import webdriver
    from selenium.webdriver.common.by import By
    from selenium.webdriver.chrome.service import Service
    from selenium.webdriver.support.ui import WebDriverWait
except ImportError:
    missing.append("python3-selenium")
chromium = shutil.which("chromium") or ("/usr/bin/chromium" if os.path.exists("/usr/bin/chromium") else None)
driver_bin = shutil.which("chromedriver") or ("/usr/bin/chromedriver" if os.path.exists("/usr/bin/chromedriver") else None)
if not chromium:
    missing.append("chromium")
if not driver_bin:
    missing.append("chromium-driver")
if missing:
    msg = "browser test: %s not installed (apt-get install chromium chromium-driver python3-selenium)" % ", ".join(missing)
    if args.require_browser:
        sys.exit("FAILED: " + msg + "; BLOCKS_REQUIRE_BROWSER is on")
    print("SKIPPED: " + msg)
    sys.exit(77)

shutil.rmtree(args.work, ignore_errors=True)
os.makedirs(args.work)
sessions = os.path.join(args.work, "sessions")
cmd = [args.blocks, "serve", "--port", "0", "--models", args.models, "--sessions", sessions, "--allow-unfinished"]  # hand-made test models
if args.data:
    cmd += ["--data", args.data]
server = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
port = None
for line in server.stdout:
    m = re.search(r"http://127\.0\.0\.1:(\d+)/", line)
    if m:
        port = int(m.group(1))
        break
if port is None:
    sys.exit("FAILED: the server did not start")
base = "http://127.0.0.1:%d" % port

opts = webdriver.ChromeOptions()
opts.binary_location = chromium
for a in ["--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--window-size=1440,1100",
          "--user-data-dir=" + os.path.join(args.work, "chrome-profile")]:
    opts.add_argument(a)
opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})  # the page's console, read at the end
driver = webdriver.Chrome(service=Service(driver_bin), options=opts)
wait = WebDriverWait(driver, 120)
failures = []


def check(cond, what):
    if not cond:
        failures.append(what)
        print("FAIL: " + what)


def text(id_):
    return driver.find_element(By.ID, id_).text


def words(s):  # the page shows text with its runs of spaces collapsed
    return " ".join(s.split())


def image_loaded(id_):
    return driver.execute_script("const i = document.getElementById(arguments[0]); return i.complete && i.naturalWidth > 0;", id_)


def idle():
    wait.until(lambda d: "working" not in d.find_element(By.TAG_NAME, "body").get_attribute("class"))


try:
    driver.get(base + "/")
    wait.until(lambda d: d.find_element(By.ID, "start-view").is_displayed())
    # The participant field's pattern is one the browser compiles (an invalid one is ignored, with a
    # console error, and then "../x" would pass).
    validity = driver.execute_script(
        "const i = document.getElementById('participant'); i.value = '../x'; const bad = i.validity.valid;"
        "i.value = 'browser01'; const good = i.validity.valid; i.value = ''; return [bad, good];")
    check(validity == [False, True], "the participant field refuses ../x and takes browser01 (got %s)" % validity)
    driver.find_element(By.ID, "participant").send_keys("browser01")
    driver.find_element(By.ID, "split").send_keys(args.split)
    driver.find_element(By.ID, "index").send_keys(str(args.index))
    driver.find_element(By.ID, "start").click()
    wait.until(lambda d: d.find_element(By.ID, "session-view").is_displayed() and image_loaded("board-img"))
    session_id = re.search(r"session=([A-Za-z0-9-]+)", driver.current_url).group(1)
    corpus_shown = text("corpus-instruction")
    check(corpus_shown and "no recorded move" not in corpus_shown, "the corpus's instruction is shown")
    # The goal as the instruction's writer saw it, beside the board, and the board's sides named.
    wait.until(lambda d: d.find_element(By.ID, "goal-box").is_displayed() and image_loaded("goal-img"))
    check("north" in text("compass") and "west" in text("compass"), "the board's sides are labelled")
    check(not driver.find_element(By.ID, "goal-note").is_displayed(), "the first move's board is as recorded: no note")
    # Reloading the page keeps the session (its key is kept for the tab).
    driver.refresh()
    wait.until(lambda d: d.find_element(By.ID, "session-view").is_displayed() and image_loaded("board-img"))
    check(text("corpus-instruction") == corpus_shown, "a reload resumes the session")

    shown = {"instructions": [], "advice": [], "errors": []}
    for move in range(2):
        corpus_now = text("corpus-instruction")
        driver.find_element(By.ID, "use-corpus").click()
        wait.until(lambda d: text("current-instruction").startswith("now: "))
        idle()
        shown["instructions"].append(text("current-instruction")[len("now: "):])
        check(shown["instructions"][-1] == corpus_now, "move %d: the corpus's instruction was taken" % (move + 1))
        if move == 1:
            # The second move's advice, then the page as a participant sees it (docs/serve_session.png):
            # the advised prediction, the region read, the first move's animation and result.
            box = driver.find_element(By.ID, "advice")
            box.clear()
            box.send_keys("the target is in the upper right")
            driver.find_element(By.ID, "give-advice").click()
            wait.until(lambda d: text("reading-verdict").startswith("read as "))
            idle()
            wait.until(lambda d: image_loaded("board-img"))
            shown["advice"].append({"text": "the target is in the upper right", "verdict": text("reading-verdict"), "ignored": []})
            if args.screenshot:
                driver.execute_script("window.scrollTo(0, 0)")
                driver.save_screenshot(args.screenshot)
        if move == 0:
            box = driver.find_element(By.ID, "advice")
            box.send_keys(args.advice)
            # Read as it is typed, before it is given: the region drawn, the unknown word listed.
            wait.until(lambda d: d.find_element(By.ID, "reading").is_displayed() and "would be read as" in text("reading-verdict"))
            preview_ignored = [c.text for c in driver.find_elements(By.CSS_SELECTOR, "#reading-ignored .chip")]
            check("zork" in preview_ignored, "the preview lists the ignored word (got %s)" % preview_ignored)
            region_pixels = driver.execute_script(
                "const c = document.getElementById('region'), g = c.getContext('2d');"
                "const d = g.getImageData(0, 0, c.width, c.height).data; let n = 0;"
                "for (let i = 0; i < d.length; i += 4) if (d[i + 2] - d[i] > 60) n++; return n;")
            check(region_pixels > 100, "the advice's region is drawn on the map (%d blue pixels)" % region_pixels)
            driver.find_element(By.ID, "give-advice").click()
            wait.until(lambda d: text("reading-verdict").startswith("read as "))
            idle()
            shown["advice"].append({"text": args.advice, "verdict": text("reading-verdict"),
                                    "ignored": [c.text for c in driver.find_elements(By.CSS_SELECTOR, "#reading-ignored .chip")]})
            # Refused advice: its reason shown, nothing changes.
            box = driver.find_element(By.ID, "advice")
            box.clear()
            box.send_keys("not in the upper right")
            driver.find_element(By.ID, "give-advice").click()
            wait.until(lambda d: text("reading-verdict").startswith("not used: "))
            idle()
            chips = [c.text for c in driver.find_elements(By.CSS_SELECTOR, "#reading-ignored .chip")]
            check(chips == [], "a refused negation lists no ignored words (got %s)" % chips)
            shown["advice"].append({"text": "not in the upper right", "verdict": text("reading-verdict"), "ignored": []})
        driver.find_element(By.ID, "go").click()
        wait.until(lambda d: d.find_element(By.ID, "animation-box").is_displayed() and image_loaded("animation")
                   and d.find_elements(By.CSS_SELECTOR, "#result-table tr"))
        idle()
        check(driver.find_element(By.ID, "animation").get_attribute("src").split("?")[0].endswith(".gif"), "the animation is a GIF")
        rows = {r.find_element(By.TAG_NAME, "th").text: r.find_element(By.TAG_NAME, "td").text
                for r in driver.find_elements(By.CSS_SELECTOR, "#result-table tr")}
        shown["errors"].append(rows)
        check(text("move-label") == "moves done: %d" % (move + 1), "the page counts the moves")
        # The goal of the next move, and a note when the board here is not the recorded one.
        as_recorded = driver.execute_script("return state.corpus && state.corpus.board ? state.corpus.board.as_recorded : null")
        if as_recorded is not None:
            check(driver.find_element(By.ID, "goal-box").is_displayed(), "move %d: the next move's goal is shown" % (move + 1))
            check(driver.find_element(By.ID, "goal-note").is_displayed() == (not as_recorded),
                  "move %d: the note says whether the board is the recorded one (as recorded: %s)" % (move + 1, as_recorded))
    # The log against what the page showed.
    participant_dir = os.path.join(sessions, "browser01")
    log = [json.loads(l) for l in open(os.path.join(participant_dir, session_id + ".jsonl"))]
    events = [e["event"] for e in log]
    check(events == ["start", "instruction", "advice", "advice", "go", "instruction", "advice", "go"], "the log's events: %s" % events)
    check([e["seq"] for e in log] == list(range(len(log))), "the log's lines are numbered in order")
    ins = [e for e in log if e["event"] == "instruction"]
    check([words(e["text"]) for e in ins] == shown["instructions"], "the logged instructions are the ones shown")
    check(all(e["from"] == "corpus" and e["gold"] for e in ins), "the logged instructions are the corpus's, with gold")
    adv = [e for e in log if e["event"] == "advice"]
    check(adv[0]["text"] == shown["advice"][0]["text"] and adv[0]["used"], "the first advice is logged as used")
    check(adv[0]["reading"]["ignored_words"] == shown["advice"][0]["ignored"], "the logged ignored words are the ones shown")
    check(shown["advice"][0]["verdict"] == "read as %s advice" % adv[0]["reading"]["kind"], "the logged kind is the one shown")
    check(not adv[1]["used"] and shown["advice"][1]["verdict"] == "not used: " + adv[1]["reading"]["refusal"],
          "the refusal logged is the one shown")
    check(adv[1]["before"] == adv[1]["after"], "refused advice changes no prediction")
    check(adv[0]["before"] != adv[0]["after"], "used advice changed the prediction, both logged")
    check(adv[2]["text"] == shown["advice"][2]["text"] and adv[2]["used"], "the second move's advice is logged as used")
    gos = [e for e in log if e["event"] == "go"]
    for g, rows in zip(gos, shown["errors"]):
        r = g["record"]
        check(rows.get("target error") == "%.2f block lengths" % r["model_error"]["target"], "the target error shown is logged")
        check(rows.get("source error") == "%.2f block lengths" % r["model_error"]["source"], "the source error shown is logged")
        check(rows.get("blocks fallen") == str(r["physics"]["fallen"]), "the blocks fallen shown are logged")
        for img in g["images"].values():
            check(os.path.exists(os.path.join(sessions, img)), "the logged image %s exists" % img)

    # The sessions page lists it with its figures.
    driver.get(base + "/sessions")
    wait.until(lambda d: d.find_elements(By.CSS_SELECTOR, "#sessions-table tbody tr[data-session='%s']" % session_id))
    row = driver.find_element(By.CSS_SELECTOR, "#sessions-table tbody tr[data-session='%s']" % session_id)
    cells = [c.text for c in row.find_elements(By.TAG_NAME, "td")]
    check(cells[0] == "browser01" and cells[5] == "2", "the sessions page shows the session's two moves: %s" % cells)
    check(cells[10] == "%.2f" % ((gos[0]["record"]["model_error"]["target"] + gos[1]["record"]["model_error"]["target"]) / 2),
          "the sessions page's mean target error is the log's")
    row.click()
    wait.until(lambda d: d.find_element(By.ID, "session-detail").is_displayed()
               and len(d.find_elements(By.CSS_SELECTOR, "#detail-events li")) == len(log))
    if args.sessions_screenshot:
        driver.save_screenshot(args.sessions_screenshot)
    # Nothing went wrong in the page's console (a pattern the browser cannot compile shows here).
    severe = [e["message"] for e in driver.get_log("browser") if e["level"] == "SEVERE"]
    check(severe == [], "the page's console has no errors: %s" % severe)
except Exception as e:  # a timeout or a missing element: what the page showed
    import traceback
    failures.append("%s: %s at %s" % (type(e).__name__, e, traceback.format_exc().splitlines()[-3].strip()))
    try:
        print("status:", text("status"))
    except Exception:
        pass
finally:
    driver.quit()
    server.terminate()
    server.wait(timeout=60)

if failures:
    print("FAILED:\n  " + "\n  ".join(failures))
    sys.exit(1)
print("browser session: every check holds")
