#!/usr/bin/env python3
"""The operator's page in a real browser (Debian's chromium, driven by
selenium through the system chromedriver; nothing is downloaded).

Run by tests/dashboard_browser.rs against a daemon it started on the
simulated rig:

    dashboard_browser.py --base http://127.0.0.1:PORT --scenario profile --screenshot PNG
    dashboard_browser.py --base http://127.0.0.1:PORT --scenario manual --token TOKEN

With `--base -` the browser starts first, the script prints `READY` and
reads the daemon's base URL from its standard input: the browser's start-up
(the heaviest part of its CPU use) is over before the daemon's run begins.

Scenario `profile` (a profile-mode config): the page's force and flexion
values change over time; the run is stopped and a profile run started from
the page, and the state becomes running; a screenshot of the running page is
saved; the e-stop disables the actuator and sets the latch (checked through
the API). Scenario `manual` (a manual-mode config with a token): every
state-changing control stays disabled until the token is entered (a wrong
one keeps them disabled), the e-stop never is; the API's 422 and 409 answers
are shown as messages; a manual setpoint is reached by the measured force;
the e-stop works with the stream closed. Both check that every request the
page made went to the daemon (Chrome's performance log).

Exits 0 when every check holds; otherwise prints what failed and exits 1.
"""

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
import urllib.request

from selenium import webdriver
from selenium.webdriver.chrome.options import Options
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.by import By
from selenium.webdriver.support.ui import Select

CHROMEDRIVER = "/usr/bin/chromedriver"
WAIT_S = 90  # a shared 2-core machine: generous, and every wait is bounded


class Failed(Exception):
    pass


def check(cond, what):
    if not cond:
        raise Failed(what)


def api(base, path, method="GET", body=None, token=None):
    req = urllib.request.Request(base + path, method=method)
    if body is not None:
        req.add_header("Content-Type", "application/json")
        req.data = json.dumps(body).encode()
    if token:
        req.add_header("Authorization", "Bearer " + token)
    try:
        with urllib.request.urlopen(req, timeout=30) as r:
            return r.status, json.loads(r.read() or b"null")
    except urllib.error.HTTPError as e:
        return e.code, json.loads(e.read() or b"null")


def wait_for(what, pred, timeout=WAIT_S, every=0.2):
    deadline = time.monotonic() + timeout
    last = None
    while time.monotonic() < deadline:
        try:
            last = pred()
        except Exception as e:  # a page still rendering: try again
            last = e
        if last and not isinstance(last, Exception):
            return last
        time.sleep(every)
    raise Failed(f"timed out waiting for {what} (last: {last!r})")


def browser(user_data):
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    check(chromium, "chromium is not installed")
    o = Options()
    o.binary_location = chromium
    for a in [
        "--headless=new",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--disable-default-apps",
        "--disable-extensions",
        "--no-first-run",
        "--no-default-browser-check",
        "--metrics-recording-only",
        "--window-size=1400,1500",
        f"--user-data-dir={user_data}",
    ]:
        o.add_argument(a)
    o.set_capability("goog:loggingPrefs", {"performance": "ALL", "browser": "ALL"})
    # The system chromedriver, given explicitly: Selenium Manager must not
    # look for (or download) a driver or a browser.
    d = webdriver.Chrome(service=Service(executable_path=CHROMEDRIVER), options=o)
    # The browser's own start page (chrome://) is not the page under test:
    # leave it and drop what it requested, so the log holds the page's only.
    d.get("about:blank")
    requests_made(d)
    return d


def text(d, id_):
    return d.find_element(By.ID, id_).text.strip()


def number(d, id_):
    t = text(d, id_)
    try:
        return float(t)
    except ValueError:
        return None


def enabled(d, id_):
    return d.find_element(By.ID, id_).is_enabled()


GUARDED = ["start-run", "stop-run", "setpoint-set", "tare", "estop-reset", "faults-reset", "setpoint-input", "profile-select"]


def requests_made(d):
    """Every URL the page asked for, from the performance log (drained)."""
    urls = []
    for entry in d.get_log("performance"):
        msg = json.loads(entry["message"])["message"]
        if msg.get("method") == "Network.requestWillBeSent":
            urls.append(msg["params"]["request"]["url"])
    return urls


def check_all_local(urls, base):
    check(urls, "the performance log shows no request at all")
    foreign = [u for u in urls if not (u.startswith(base + "/") or u == base or u.startswith("data:"))]
    check(not foreign, f"requests left the daemon: {foreign}")
    print(f"  {len(urls)} requests, every one to {base}")


def changes(d, id_, seconds):
    seen = set()
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        v = number(d, id_)
        if v is not None:
            seen.add(v)
        time.sleep(0.25)
    return seen


def estop_and_check(d, base):
    check(enabled(d, "estop"), "the e-stop button is disabled")
    d.find_element(By.ID, "estop").click()
    s = wait_for(
        "the API to report the actuator disabled and the latch set",
        lambda: (lambda s: s if (s["supervisor"]["estop_latched"] and s["quad"]["enabled"] is False) else None)(
            api(base, "/api/v1/status")[1]
        ),
    )
    print(f"  e-stop: state {s['state']}, enabled {s['quad']['enabled']}, latched {s['supervisor']['estop_latched']}")
    wait_for("the page to show the e-stop", lambda: "estopped" in text(d, "state") and "LATCHED" in text(d, "estop-latch"))
    wait_for("the page to say the e-stop went through", lambda: "E-STOP" in text(d, "message"))


def scenario_profile(d, base, screenshot):
    d.get(base + "/")
    wait_for("the stream to be live", lambda: text(d, "stream-status") == "live")
    wait_for("the first run to be running", lambda: text(d, "state") == "running")
    forces = changes(d, "measured", 4)
    flexions = changes(d, "flexion", 4)
    print(f"  {len(forces)} distinct force values, {len(flexions)} distinct flexion values in 4 s")
    check(len(forces) >= 3, f"the measured force did not change: {sorted(forces)}")
    check(len(flexions) >= 3, f"the flexion did not change: {sorted(flexions)}")
    check(not text(d, "control-message"), "a message before any action")

    # No token configured: every control is enabled, the token form hidden.
    for b in GUARDED:
        check(enabled(d, b), f"{b} is disabled though no token is configured")
    check(not d.find_element(By.ID, "token-form").is_displayed(), "token form shown without a token")

    # Starting a second run is refused, and the page says why.
    profile = Select(d.find_element(By.ID, "profile-select"))
    names = [o.get_attribute("value") for o in profile.options]
    check(len(names) >= 2, f"profiles on offer: {names}")
    d.find_element(By.ID, "start-run").click()
    wait_for("the 409 as a message", lambda: "409" in text(d, "control-message"))
    print(f"  busy start: {text(d, 'control-message')}")

    # Stop, then start the other profile from the page.
    d.find_element(By.ID, "stop-run").click()
    wait_for("the run to stop", lambda: api(base, "/api/v1/runs")[1]["current"] is None)
    profile.select_by_value(names[1])
    d.find_element(By.ID, "start-run").click()
    wait_for("the new run's state to be running (API)", lambda: api(base, "/api/v1/status")[1]["state"] == "running")
    wait_for("the new run's state to be running (page)", lambda: text(d, "state") == "running")
    runs = api(base, "/api/v1/runs")[1]
    check(runs["current"]["profile"] == names[1], f"current run {runs['current']}")
    # The stopped run is listed with a link to its recording, which downloads.
    link = wait_for("the stopped run's download link", lambda: d.find_elements(By.CSS_SELECTOR, "#runs a[download]"))
    href = link[0].get_attribute("href")
    check(href.startswith(base + "/api/v1/recordings/"), f"download link {href}")
    with urllib.request.urlopen(href, timeout=30) as r:
        head = r.read(8)
    check(head.startswith(b"\x89MCAP"), f"the download is not an MCAP file: {head!r}")
    print(f"  download {href.rsplit('/', 1)[1]}: MCAP")

    # Let the plots fill, then the screenshot of the running page.
    wait_for("the force to follow the profile", lambda: (number(d, "measured") or 0) > 100, timeout=WAIT_S)
    time.sleep(6)
    os.makedirs(os.path.dirname(screenshot), exist_ok=True)
    check(d.save_screenshot(screenshot), "screenshot not saved")
    print(f"  screenshot {screenshot}")

    estop_and_check(d, base)
    check_all_local(requests_made(d), base)


def scenario_manual(d, base, token):
    d.get(base + "/")
    wait_for("the stream to be live", lambda: text(d, "stream-status") == "live")
    wait_for("the page to know a token is needed", lambda: "token needed" in text(d, "token-status"))
    for b in GUARDED:
        check(not enabled(d, b), f"{b} is enabled without the token")
    check(enabled(d, "estop"), "the e-stop is disabled without the token")
    check(d.find_element(By.ID, "token-form").is_displayed(), "no token form")

    # A wrong token keeps them disabled.
    d.find_element(By.ID, "token-input").send_keys("wrong")
    d.find_element(By.ID, "token-submit").click()
    wait_for("the refusal", lambda: "refused" in text(d, "message"))
    for b in GUARDED:
        check(not enabled(d, b), f"{b} is enabled with a wrong token")
    # The right one enables them.
    d.find_element(By.ID, "token-input").clear()
    d.find_element(By.ID, "token-input").send_keys(token)
    d.find_element(By.ID, "token-submit").click()
    wait_for("the controls to be enabled", lambda: all(enabled(d, b) for b in GUARDED))
    print("  controls disabled without the token, enabled with it; e-stop always enabled")

    lim = text(d, "limits")
    check("0–1100 N" in lim, f"limits shown: {lim!r}")
    box = d.find_element(By.ID, "setpoint-input")
    box.clear()
    box.send_keys("5000")
    d.find_element(By.ID, "setpoint-set").click()
    wait_for("the 422 as a message", lambda: "422" in text(d, "control-message") and "limits.quad_max_n" in text(d, "control-message"))
    print(f"  out of range: {text(d, 'control-message')}")

    wait_for("the knee at 30°", lambda: abs((number(d, "flexion") or 0) - 30.0) < 0.5)
    box.clear()
    box.send_keys("200")
    d.find_element(By.ID, "setpoint-set").click()
    wait_for("the setpoint accepted", lambda: "done" in text(d, "control-message"))
    wait_for("the page's measured force at 200 N", lambda: abs((number(d, "measured") or 0) - 200.0) < 5.0)
    s = api(base, "/api/v1/status")[1]
    check(abs(s["quad"]["measured_n"] - 200.0) < 5.0, f"API measured {s['quad']['measured_n']}")
    print(f"  setpoint 200 N reached: page {text(d, 'measured')} N, API {s['quad']['measured_n']:.1f} N")

    # The stream down (closed by hand): the e-stop still works.
    d.execute_script("stream.close(); streamUp(false);")
    check(text(d, "stream-status") == "stream down", "stream still shown live")
    estop_and_check(d, base)
    # Refusals are shown: a run cannot start while the e-stop is latched.
    d.find_element(By.ID, "start-run").click()
    wait_for("the 409 as a message", lambda: "409" in text(d, "control-message"))
    print(f"  start while latched: {text(d, 'control-message')}")
    check_all_local(requests_made(d), base)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--base", required=True, help="http://127.0.0.1:PORT of the daemon, or - to read it after READY")
    p.add_argument("--scenario", choices=["profile", "manual"], required=True)
    p.add_argument("--token")
    p.add_argument("--screenshot")
    a = p.parse_args()
    user_data = tempfile.mkdtemp(prefix="kneerig-chromium-")
    d = None
    try:
        d = browser(user_data)
        d.set_page_load_timeout(60)
        if a.base == "-":
            print("READY", flush=True)
            a.base = sys.stdin.readline().strip()
        check(a.base.startswith("http://127.0.0.1:"), f"the daemon must be on loopback, not {a.base!r}")
        print(f"scenario {a.scenario} on {a.base}")
        if a.scenario == "profile":
            check(a.screenshot, "--screenshot is needed")
            scenario_profile(d, a.base, a.screenshot)
        else:
            check(a.token, "--token is needed")
            scenario_manual(d, a.base, a.token)
        print("ok")
        return 0
    except Failed as e:
        print(f"FAILED: {e}", file=sys.stderr)
        if d is not None:
            try:
                for entry in d.get_log("browser"):
                    print(f"  console: {entry['message']}", file=sys.stderr)
                shot = os.path.join(tempfile.gettempdir(), f"kneerig-dashboard-failed-{a.scenario}.png")
                d.save_screenshot(shot)
                print(f"  screenshot of the failure: {shot}", file=sys.stderr)
            except Exception:
                pass
        return 1
    finally:
        if d is not None:
            d.quit()
        shutil.rmtree(user_data, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
