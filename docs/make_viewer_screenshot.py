"""Take the README's picture of the 3D view: ``python docs/make_viewer_screenshot.py``.

Learns the module on 3 TLs (a few seconds), writes its layout with ``sbc layout init``,
starts ``sbc run --view`` on the kinematic backend, opens the page in headless Chromium
(as the browser tests do) and takes a screenshot a few seconds into the run, while the
robot works: ``docs/images/viewer.png``.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.browser import CHROMIUM_ARGS, NO_NOTICES, SCENE_SHOWN, Command, chromium, free_port  # noqa: E402

OUT = ROOT / "docs" / "images" / "viewer.png"
SIZE = (1100, 640)
#: Wall seconds into the run (at 1x) when the picture is taken.
AT_S = 12.0


def main() -> None:
    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory() as tmp:
        cm, layout = Path(tmp) / "module.json", Path(tmp) / "layout.toml"
        for argv in (
            ["learn", "--tls", "3", "--agents", "multi", "--episodes", "3000", "--out", str(cm),
             "--curve", str(Path(tmp) / "curve.png")],
            ["layout", "init", "--tls", "3", "--out", str(layout)],
        ):  # fmt: skip
            assert Command(*argv).proc.wait(timeout=300) == 0, argv
        port = free_port()
        run = Command(
            "run", str(cm), "--interface", "kinematic", "--layout", str(layout), "--seed", "2",
            "--view", "--view-port", str(port),
        )  # fmt: skip
        try:
            run.wait_for("waiting for a browser")
            with sync_playwright() as p:
                browser = p.chromium.launch(executable_path=chromium(), args=CHROMIUM_ARGS)
                page = browser.new_page(viewport={"width": SIZE[0], "height": SIZE[1]})
                page.goto(f"http://127.0.0.1:{port}")
                page.add_style_tag(content=NO_NOTICES)
                page.wait_for_function(SCENE_SHOWN, timeout=120_000, polling=250)
                time.sleep(AT_S)
                page.screenshot(path=str(OUT))
                browser.close()
        finally:
            run.kill()
    print(OUT)


if __name__ == "__main__":
    main()
