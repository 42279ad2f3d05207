"""Render a dive plan's page in headless Chromium and check it against its own JSON.

    python scripts/check_plan_page.py runs/plan [--browser chromium] [--screenshot plan.png]

Chromium loads ``DIR/plan.html`` from disk with the network off, runs it, and dumps the DOM it
built; the check then reads the page's inline JSON twin back from that DOM and requires it to
equal ``DIR/plan.json``, every chart to have decoded (a non-zero natural width, measured by a
script in the page's own context), and every figure the page prints for a program (its verdict,
predicted success and interval, docking box, limits) to be the one in the JSON. Prints a JSON
report; exits 1 if any check fails.
"""

from __future__ import annotations

import argparse
import html
import json
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

PROBE = """<script>window.addEventListener('load', () => {
  const imgs = [...document.images];
  const out = document.createElement('pre'); out.id = 'probe';
  out.textContent = JSON.stringify({images: imgs.length,
    decoded: imgs.filter(i => i.complete && i.naturalWidth > 0).length,
    twin: JSON.parse(document.getElementById('plan-data').textContent)});
  document.body.appendChild(out);
});</script>"""


def _browser(name: str | None) -> str:
    for cand in ([name] if name else ["chromium", "chromium-browser", "google-chrome"]):
        path = shutil.which(cand)
        if path:
            return path
    raise SystemExit(f"check_plan_page: no browser found ({name or 'chromium'}); install one")


def _pct(x: float) -> str:
    return f"{100 * x:.0f} %"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dir", type=Path, help="the plan's directory (plan.html, plan.json)")
    ap.add_argument("--browser", help="the browser's executable (default: chromium)")
    ap.add_argument("--screenshot", type=Path, help="also write a screenshot (PNG)")
    args = ap.parse_args(argv)
    page_path, json_path = args.dir / "plan.html", args.dir / "plan.json"
    for p in (page_path, json_path):
        if not p.is_file():
            raise SystemExit(f"check_plan_page: {p}: no such file")
    plan = json.loads(json_path.read_text())
    browser = _browser(args.browser)
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-extensions",
             "--proxy-server=127.0.0.1:9", "--virtual-time-budget=5000"]  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        probed = Path(tmp) / "plan.html"
        probed.write_text(page_path.read_text().replace("</body>", PROBE + "</body>"))
        dom = subprocess.run([browser, *flags, "--dump-dom", probed.as_uri()],
                             capture_output=True, text=True, timeout=120)  # fmt: skip
        if args.screenshot is not None:
            subprocess.run([browser, *flags, f"--screenshot={args.screenshot.resolve()}",
                            "--window-size=1200,3000", page_path.resolve().as_uri()],
                           capture_output=True, text=True, timeout=120)  # fmt: skip
    m = re.search(r'<pre id="probe">(.*?)</pre>', dom.stdout, re.S)
    checks: dict[str, bool] = {"rendered": bool(m)}
    probe = json.loads(html.unescape(m.group(1))) if m else {}
    checks["twin_is_plan_json"] = probe.get("twin") == plan
    checks["charts_decoded"] = bool(probe) and probe["images"] > 0 and (
        probe["decoded"] == probe["images"])  # fmt: skip
    text = html.unescape(re.sub(r"<[^>]+>", " ", dom.stdout))
    text = re.sub(r"\s+", " ", text)
    missing = []
    for p in plan["programs"]:
        r = p["report"]
        pred = r["predicted_success"]
        want = [r["verdict"], _pct(pred["p"]), _pct(pred["interval"][0]),
                _pct(pred["interval"][1]), f"{r['docking_box']['scale']:.0%} of the envelope"]
        for lim in p["limits"]:
            if lim["design_limit"] is not None:
                want += [f"{lim['design_limit']:.3g}", f"{lim['operational_limit']:.3g}"]
        missing += [f"{p['task']}: {w}" for w in want if w not in text]
    checks["figures_from_json"] = not missing
    report = {"browser": Path(browser).name,
              "version": subprocess.run([browser, "--version"], capture_output=True,
                                        text=True).stdout.strip(),
              "page": str(page_path), "bytes": page_path.stat().st_size,
              "images": probe.get("images"), "decoded": probe.get("decoded"),
              "checks": checks, "missing": missing, "ok": all(checks.values())}  # fmt: skip
    json.dump(report, sys.stdout, indent=2)
    print()
    return 0 if report["ok"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
