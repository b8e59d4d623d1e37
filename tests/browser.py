"""Headless Chromium for the HTML pages' tests: a page's DOM after its scripts ran, and the
network requests the page made (Chromium's NetLog)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def chromium(*args: str, profile) -> subprocess.CompletedProcess:
    exe = shutil.which("chromium")
    if exe is None:
        # .ci/run installs Debian's chromium when it can (root, or sudo) and then requires it
        assert not os.environ.get("COSIM_REQUIRE_BROWSER"), "chromium went missing"
        pytest.skip("chromium is not installed (.ci/run installs it as root): not rendered")
    return subprocess.run(
        [exe, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", *args],
        capture_output=True,
        text=True,
        timeout=180,
    )


def page_requests(netlog: Path) -> list[str]:
    """The URLs the page asked for, from Chromium's NetLog: the requests with an initiator
    (the browser's own, such as its update checks, have none: "not an origin")."""
    log = json.loads(netlog.read_text())
    names = {v: k for k, v in log["constants"]["logEventTypes"].items()}
    urls, from_page = {}, set()
    for event in log["events"]:
        params, source = event.get("params", {}), event["source"]["id"]
        if "url" in params:
            urls.setdefault(source, params["url"])
        if names[event["type"]] == "URL_REQUEST_START_JOB":
            if params.get("initiator", "not an origin") != "not an origin":
                from_page.add(source)
    return sorted(urls[s] for s in from_page if s in urls)


def rendered(url: str, folder: Path) -> tuple[str, list[str]]:
    """The DOM of ``url`` after its scripts ran (20 s of virtual time), and the URLs the page
    requested."""
    netlog = folder / "netlog.json"
    done = chromium(
        f"--log-net-log={netlog}", "--virtual-time-budget=20000", "--dump-dom", url,
        profile=folder / "profile",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    return done.stdout, page_requests(netlog)
