"""CI: the wheel of `pip install .` (not -e) has everything the annotation tool needs, web/ included.

Run with the Python of a venv holding the installed wheel, from a directory outside the checkout: checks that
``annotator`` and ``detta_studio`` are imported from that venv (not from the checkout), writes a one-second
synthetic recording with the installed ``detta``, starts ``detta annotate`` on a free loopback port and fetches
its page, every JS module the page loads and the API docs; then runs ``detta demo`` there. Exits non-zero with the reason on the first failure.
"""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
import urllib.request
from pathlib import Path

IMPORT = re.compile(r'from "\./([\w-]+\.js)"')


def fetch(url: str) -> tuple[str, str]:
    """The body (text) and media type of a GET that must answer 200."""
    with urllib.request.urlopen(url, timeout=30) as response:
        assert response.status == 200, f"{url}: HTTP {response.status}"
        return response.read().decode(), response.headers.get_content_type()


def main() -> int:
    prefix = Path(sys.prefix).resolve()
    for name in ("annotator", "detta_studio"):
        origin = Path(importlib.util.find_spec(name).origin).resolve()
        assert prefix in origin.parents, f"{name} is imported from {origin}, not from the installed wheel in {prefix}"
    from detta_studio.paths import RECORDINGS_DIR

    assert prefix not in RECORDINGS_DIR.resolve().parents, f"generated recordings would go into the venv: {RECORDINGS_DIR}"
    web = Path(importlib.util.find_spec("annotator").origin).parent / "web"
    assert (web / "index.html").is_file() and not web.is_symlink(), f"{web}: the wheel holds no copy of web/"

    detta = str(prefix / "bin" / "detta")
    subprocess.run([detta, "synth", "--out", "wheel-check.mcap", "--duration", "1", "--people", "2", "--no-progress"],
                   check=True)
    server = subprocess.Popen([detta, "annotate", "wheel-check.mcap", "--port", "0"], stdout=subprocess.PIPE, text=True)
    try:
        url = next((m[1] for line in server.stdout if (m := re.search(r"open (http://\S+)", line))), None)
        assert url, f"detta annotate printed no URL (exit {server.poll()})"
        page, media = fetch(url)
        assert media == "text/html" and 'src="/static/js/main.js"' in page, f"{url}: not the annotator's page"
        modules, seen = ["main.js"], set()
        while modules:  # main.js and every module it imports, transitively
            name = modules.pop()
            seen.add(name)
            source, media = fetch(f"{url}static/js/{name}")
            assert media == "text/javascript", f"static/js/{name}: served as {media}"
            modules += [m for m in IMPORT.findall(source) if m not in seen]
        docs, _ = fetch(f"{url}docs")
        assert "/docs/swagger-ui-bundle.js" in docs
        fetch(f"{url}docs/swagger-ui-bundle.js")
        print(f"wheel check: {url} served the page, {len(seen)} JS modules and /docs from {prefix}")
    finally:
        server.terminate()
        server.wait(10)
    home = Path("home").resolve()  # the demo renders its sample recording into ~/.cache/detta/recordings
    subprocess.run([detta, "demo", "--out", "demo", "--no-serve", "--no-progress"], check=True,
                   env={**os.environ, "HOME": str(home), "XDG_CACHE_HOME": str(home / ".cache")})
    written = sorted(path.name for path in Path("demo").iterdir())
    for name in ("results.mcap", "report.html", "tracking.json"):
        assert name in written, f"detta demo wrote no {name} (it wrote {written})"
    assert (home / ".cache" / "detta" / "recordings" / "synthetic-seed0.mcap").is_file(), "no sample recording in the cache"
    print(f"wheel check: detta demo wrote {', '.join(written)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
