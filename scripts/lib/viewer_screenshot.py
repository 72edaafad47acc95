"""A screenshot of the real Rerun viewer showing a recording, once loaded.

Run by scripts/viewer-screenshot.sh with the interpreter of the pinned
rerun-sdk venv (scripts/rerun-cli.sh): starts `rerun --headless` on the
recording (the viewer app in an offscreen harness, drawn by Mesa's software
Vulkan driver), asks it for a screenshot once a second over its gRPC port
(bound to 127.0.0.1, a free port) until two in a row are the same, and
stops it.

    python viewer_screenshot.py RERUN_BIN RECORDING.rrd OUT.png WIDTHxHEIGHT
"""

import hashlib
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time

from rerun.experimental import ViewerClient

SETTLE_TRIES = 40


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def main() -> int:
    rerun_bin, rrd, out, size = sys.argv[1:5]
    work = tempfile.mkdtemp(prefix="viewer-screenshot-")
    port = free_port()
    log = open(os.path.join(work, "rerun.log"), "w")
    # A fresh HOME: no layout remembered from an earlier session.
    env = dict(os.environ, HOME=work, XDG_CONFIG_HOME=work, XDG_DATA_HOME=work, CI="1")
    # Its own process group: `rerun` is the SDK's Python wrapper, which runs
    # the real viewer binary as a child; ending the wrapper alone left that
    # child running (400 MB, a port, CPU) after every screenshot.
    # VIEWER_ARGS: more of the viewer's own flags (scripts/viewer-memory.sh
    # passes --memory-limit).
    extra = os.environ.get("VIEWER_ARGS", "").split()
    viewer = subprocess.Popen(
        [rerun_bin, "--headless", "--bind", "127.0.0.1", "--port", str(port),
         "--window-size", size, *extra, rrd],
        stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True,
    )
    try:
        client = None
        for _ in range(100):
            if viewer.poll() is not None:
                break
            try:
                client = ViewerClient.connect(f"rerun+http://127.0.0.1:{port}/proxy")
                break
            except Exception:
                time.sleep(0.2)
        previous = None
        for i in range(SETTLE_TRIES):
            time.sleep(1.0)
            if viewer.poll() is not None or client is None:
                log.flush()
                sys.stderr.write("viewer-screenshot: the viewer exited; its log:\n")
                sys.stderr.write(open(log.name).read()[-3000:])
                return 1
            shot = os.path.join(work, f"shot-{i}.png")
            client.save_screenshot(shot)
            for _ in range(100):
                if os.path.exists(shot) and os.path.getsize(shot) > 0:
                    break
                time.sleep(0.1)
            time.sleep(0.2)  # the file is written in one go; let it close
            digest = hashlib.sha256(open(shot, "rb").read()).hexdigest()
            if digest == previous:
                os.replace(shot, out)
                sys.stderr.write(f"viewer-screenshot: {out} ({size}, settled after {i + 1} s)\n")
                return 0
            previous = digest
        os.replace(shot, out)
        sys.stderr.write(f"viewer-screenshot: {out} ({size}, still changing after {SETTLE_TRIES} s)\n")
        return 0
    finally:
        stop_group(viewer)


def stop_group(viewer: subprocess.Popen) -> None:
    """SIGTERM to the viewer's whole process group, SIGKILL after 10 s."""
    def signal_group(sig):
        try:
            os.killpg(viewer.pid, sig)
        except ProcessLookupError:
            pass
    signal_group(signal.SIGTERM)
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and group_alive(viewer.pid):
        viewer.poll()
        time.sleep(0.1)
    signal_group(signal.SIGKILL)
    viewer.wait()


def group_alive(pgid: int) -> bool:
    """Whether any process of the group is left (zombies do not count)."""
    for pid in os.listdir("/proc"):
        if not pid.isdigit():
            continue
        try:
            stat = open(f"/proc/{pid}/stat").read()
        except OSError:
            continue
        fields = stat.rsplit(")", 1)[1].split()
        if fields[0] != "Z" and int(fields[2]) == pgid:
            return True
    return False


if __name__ == "__main__":
    sys.exit(main())
