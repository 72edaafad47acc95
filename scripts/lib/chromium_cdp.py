"""A screenshot of a page in headless Chromium once it has settled.

    chromium_cdp.py CHROMIUM URL OUT.png WIDTHxHEIGHT MAX_S PROFILE_DIR

Drives Chromium over the DevTools protocol on a pipe (--remote-debugging-pipe:
fd 3 in, fd 4 out, JSON messages ended by NUL; no port, no websocket) and
takes a screenshot every second of real time until three in a row are the
same (the page has loaded and drawn), at most MAX_S seconds. Exit 0 with OUT.png
written (the last shot if it never settled, said on stderr); 1 on failure.
"""

import base64
import hashlib
import json
import os
import subprocess
import sys
import time


class Pipe:
    def __init__(self, to_browser, from_browser):
        self.w, self.r = to_browser, from_browser
        self.buf = b""
        self.next_id = 0

    def call(self, method, params=None, session=None, timeout=60):
        self.next_id += 1
        msg = {"id": self.next_id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        os.write(self.w, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            while b"\0" in self.buf:
                raw, self.buf = self.buf.split(b"\0", 1)
                reply = json.loads(raw)
                if reply.get("id") == self.next_id:
                    if "error" in reply:
                        raise RuntimeError(f"{method}: {reply['error']}")
                    return reply.get("result", {})
            chunk = os.read(self.r, 1 << 20)
            if not chunk:
                raise RuntimeError("chromium closed the pipe")
            self.buf += chunk
        raise RuntimeError(f"{method}: no answer in {timeout} s")


def main():
    chromium, url, out, size, max_s, profile = sys.argv[1:7]
    width, height = (int(v) for v in size.split("x"))
    a_r, a_w = os.pipe()  # us -> chromium (its fd 3)
    b_r, b_w = os.pipe()  # chromium -> us (its fd 4)

    def fds():
        os.dup2(a_r, 3)
        os.dup2(b_w, 4)

    log = open(os.path.join(profile, "chromium.log"), "w")
    browser = subprocess.Popen(
        [chromium, "--headless=new", "--no-sandbox", "--remote-debugging-pipe",
         "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
         f"--window-size={width},{height}", "--hide-scrollbars",
         f"--user-data-dir={profile}", "--no-first-run", "--no-default-browser-check",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--disable-default-apps", "--disable-breakpad", "--metrics-recording-only",
         # Nothing leaves the machine: every request not to loopback goes to a proxy that is not there.
         "--proxy-server=http://127.0.0.1:9", "about:blank"],
        preexec_fn=fds, pass_fds=(3, 4), stdout=log, stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    os.close(a_r)
    os.close(b_w)
    pipe = Pipe(a_w, b_r)
    try:
        targets = pipe.call("Target.getTargets")["targetInfos"]
        page = next(t for t in targets if t["type"] == "page")
        session = pipe.call("Target.attachToTarget", {"targetId": page["targetId"], "flatten": True})["sessionId"]
        pipe.call("Emulation.setDeviceMetricsOverride",
                  {"width": width, "height": height, "deviceScaleFactor": 1, "mobile": False}, session)
        pipe.call("Page.enable", session=session)
        pipe.call("Page.navigate", {"url": url}, session)
        t0 = time.monotonic()
        previous, shot, settled, same = None, None, False, 0
        while time.monotonic() - t0 < float(max_s):
            time.sleep(1.0)
            shot = base64.b64decode(pipe.call("Page.captureScreenshot", {"format": "png"}, session)["data"])
            digest = hashlib.sha256(shot).hexdigest()
            same = same + 1 if digest == previous else 0
            if same >= 2:
                settled = True
                break
            previous = digest
        if shot is None:
            raise RuntimeError("no screenshot taken")
        with open(out, "wb") as f:
            f.write(shot)
        how = f"settled after {time.monotonic() - t0:.0f} s" if settled else f"still changing after {max_s} s"
        sys.stderr.write(f"chromium-screenshot: {out} ({size}, {how})\n")
        return 0
    except Exception as e:  # noqa: BLE001 - one line and the log for any failure
        log.flush()
        sys.stderr.write(f"chromium-screenshot: {e}; chromium's log:\n")
        sys.stderr.write(open(log.name).read()[-3000:])
        return 1
    finally:
        try:
            os.killpg(browser.pid, 15)
        except ProcessLookupError:
            pass
        try:
            browser.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(browser.pid, 9)
            browser.wait()


if __name__ == "__main__":
    sys.exit(main())
