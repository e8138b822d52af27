"""End to end in real headless Chromium (Debian's chromium, driven by playwright): annotate a person, reload, find
everything again; edit by mouse and keyboard; two tabs editing one person."""

from __future__ import annotations

import shutil
import threading
from urllib.parse import urlsplit

import pytest

from annotator.app import AnnotatorConfig, create_app
from annotator.server import listen, url_of
from tests.annotator.recordings import walker_boxes

pytestmark = pytest.mark.browser

CHROMIUM = "/usr/bin/chromium"
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]


class Server:
    """The app on a free loopback port, served by uvicorn in a thread."""

    def __init__(self, config: AnnotatorConfig) -> None:
        import uvicorn

        self.app = create_app(config)
        self.socket = listen("127.0.0.1", 0)
        self.url = url_of(self.socket)
        self.server = uvicorn.Server(uvicorn.Config(self.app, log_level="warning", lifespan="off"))
        self.thread = threading.Thread(target=self.server.run, kwargs={"sockets": [self.socket]}, daemon=True)
        self.thread.start()
        while not self.server.started:
            self.thread.join(0.02)

    def stop(self) -> None:
        self.server.should_exit = True
        self.thread.join(10)
        self.socket.close()
        self.app.state.close()


@pytest.fixture(scope="module")
def chromium(tmp_path_factory):
    if not shutil.which(CHROMIUM):
        pytest.skip(f"{CHROMIUM} is missing (apt-get install -y chromium)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        context = playwright.chromium.launch_persistent_context(
            str(tmp_path_factory.mktemp("chromium-profile")), executable_path=CHROMIUM, args=FLAGS, headless=True,
            viewport={"width": 1280, "height": 800})

        def loopback_only(route):
            host = urlsplit(route.request.url).hostname
            if host in ("127.0.0.1", "localhost"):
                route.continue_()
            else:
                route.abort()

        context.route("**/*", loopback_only)
        yield context
        context.close()


@pytest.fixture
def server(recording_path, tmp_path):
    running = Server(AnnotatorConfig(recording=recording_path, db=tmp_path / "browser.sqlite"))
    yield running
    running.stop()


class Tool:
    """One browser tab on the annotator, with helpers in image coordinates."""

    def __init__(self, context, url: str) -> None:
        self.page = context.new_page()
        self.errors: list[str] = []
        self.page.on("pageerror", lambda error: self.errors.append(str(error)))
        self.page.goto(url)
        self.ready()

    def ready(self) -> None:
        self.page.wait_for_function("window.annotator && window.annotator.state.image !== null", timeout=20_000)

    def at(self, x: float, y: float) -> tuple[float, float]:
        return tuple(self.page.evaluate(f"window.annotator.imageToClient({x}, {y})"))

    def click(self, x: float, y: float, button: str = "left") -> None:
        self.page.mouse.click(*self.at(x, y), button=button)

    def drag(self, start: tuple[float, float], end: tuple[float, float]) -> None:
        self.page.mouse.move(*self.at(*start))
        self.page.mouse.down()
        for step in (0.25, 0.5, 0.75, 1.0):
            self.page.mouse.move(*self.at(start[0] + step * (end[0] - start[0]), start[1] + step * (end[1] - start[1])))
        self.page.mouse.up()

    def saved(self) -> None:
        self.page.evaluate("window.annotator.idle()")
        self.page.wait_for_function("document.getElementById('save-state').textContent === 'saved'")

    def row(self, frame: int, track: int) -> dict | None:
        rows = self.page.evaluate(f"fetch('/api/frames/{frame}/annotations').then(r => r.json())")["annotations"]
        return next((r for r in rows if r["track_id"] == track), None)

    def people(self) -> str:
        return self.page.inner_text("#people")


JOINTS = [(80, 72), (80, 86), (68, 92), (92, 92), (64, 112), (96, 112), (62, 130), (98, 130)]
"""Where the test clicks the 8 joints of the person in the box (60, 60, 40, 120) of frame 0, image px."""


def test_annotate_a_person_reload_and_find_everything(chromium, server):
    tool = Tool(chromium, server.url)
    tool.drag((60, 60), (100, 180))
    tool.page.keyboard.press("3")  # head yaw bin +45°: looking towards the camera and the image's right
    tool.page.keyboard.press("k")
    assert "head" in tool.page.inner_text("#banner")
    for index, (x, y) in enumerate(JOINTS):
        if index == 3:
            assert "right shoulder" in tool.page.inner_text("#banner")
        tool.click(x, y, button="right" if index == 5 else "left")  # right elbow occluded
    tool.saved()
    assert tool.page.inner_text("#mode-label") == "edit"  # the only person is done: skeleton mode ends

    tool.page.reload()
    tool.ready()
    assert "track 0" in tool.people() and "yaw 45° · 8/8 joints" in tool.people()
    row = tool.row(0, 0)
    assert row["box"] == pytest.approx([60, 60, 40, 120], abs=0.5)
    assert row["head_yaw_deg"] == 45.0 and row["keyframe"] is True
    assert [j[2] for j in row["joints"]] == [2, 2, 2, 2, 2, 1, 2, 2]
    for (x, y, _), (cx, cy) in zip(row["joints"], JOINTS):
        assert (x, y) == pytest.approx((cx, cy), abs=0.6)
    tool.page.click("#people li")  # the panel shows what is stored
    assert "occluded" in tool.page.inner_text("#track-details")
    assert tool.errors == []


def test_mouse_and_keyboard_edits_undo_redo_and_interpolation(chromium, server):
    tool = Tool(chromium, server.url)
    tool.drag((60, 60), (100, 180))
    tool.saved()
    # Drag the head dial: from the head towards the image's right means +90°.
    tool.drag((80, 72), (110, 72))
    tool.saved()
    assert tool.row(0, 0)["head_yaw_deg"] == pytest.approx(90.0, abs=0.5)
    # Move the box by dragging inside it, resize it by its bottom-right handle.
    tool.drag((80, 150), (90, 150))
    tool.saved()
    assert tool.row(0, 0)["box"][:2] == pytest.approx([70, 60], abs=0.6)
    tool.drag((110, 180), (120, 190))
    tool.saved()
    assert tool.row(0, 0)["box"][2:] == pytest.approx([50, 130], abs=0.6)
    tool.page.keyboard.press("Control+z")
    tool.saved()
    assert tool.row(0, 0)["box"][2:] == pytest.approx([40, 120], abs=0.6)
    tool.page.keyboard.press("Control+Shift+z")
    tool.saved()
    assert tool.row(0, 0)["box"][2:] == pytest.approx([50, 130], abs=0.6)

    # Frame 4: draw the same track again (it is selected and has no box there), then fill frames 1-3 linearly.
    for _ in range(4):
        tool.page.keyboard.press("ArrowRight")
    tool.page.wait_for_function("document.getElementById('frame-label').textContent.startsWith('frame 4 ')")
    tool.drag((110, 60), (150, 180))
    tool.saved()
    assert tool.row(4, 0) is not None
    tool.page.keyboard.press("l")
    tool.saved()
    tool.page.wait_for_function("fetch('/api/frames/2/annotations').then(r => r.json()).then(d => d.annotations.length === 1)")
    middle = tool.row(2, 0)
    assert middle["keyframe"] is False and middle["source"] == "interpolated"
    assert middle["box"][0] == pytest.approx((70 + 110) / 2, abs=1.0)
    assert tool.page.is_visible("#interpolate-buttons button:has-text('g-h')")  # G: the g-h filter's fill

    # Split the track at frame 4 and find the new id in the progress view.
    tool.page.keyboard.press("s")
    tool.saved()
    tool.page.wait_for_function("fetch('/api/frames/4/annotations').then(r => r.json()).then(d => d.annotations[0].track_id === 1)")
    tool.page.keyboard.press("p")
    tool.page.wait_for_selector("#progress-table tbody tr[data-track='1']")
    assert len(tool.page.query_selector_all("#progress-table tbody tr")) == 2
    tool.page.keyboard.press("Escape")
    tool.page.keyboard.press("?")
    assert tool.page.is_visible("#help")
    assert tool.errors == []


def test_two_tabs_never_overwrite_each_other_silently(chromium, server):
    a = Tool(chromium, server.url)
    box = walker_boxes(0)[0]
    a.drag((box[0], box[1]), (box[0] + box[2], box[1] + box[3]))
    a.saved()
    b = Tool(chromium, server.url)  # opens frame 0 with the person at its current version
    b.page.click("#people li")
    a.page.keyboard.press("6")  # tab A: looking right
    a.saved()
    b.page.keyboard.press("4")  # tab B, stale: looking left → refused, and B shows what A saved
    b.saved()
    b.page.wait_for_selector(".toast.warn")
    assert "changed elsewhere" in b.page.inner_text("#toasts")
    assert b.row(0, 0)["head_yaw_deg"] == 90.0
    b.page.wait_for_function("document.getElementById('yaw-value').textContent === '90.0°'")
    # B can edit again from the reloaded version.
    b.page.keyboard.press("8")
    b.saved()
    assert a.row(0, 0)["head_yaw_deg"] == 180.0
    assert a.errors == [] and b.errors == []


def test_the_api_docs_work_offline(chromium, server):
    """/docs is Swagger UI from the server's own files: every request stays on 127.0.0.1 and every endpoint shows."""
    page = chromium.new_page()
    requests: list[str] = []
    page.on("request", lambda request: requests.append(request.url))
    page.goto(f"{server.url}docs")
    page.wait_for_selector(".opblock-summary-path", timeout=20_000)
    paths = {element.inner_text().replace("\u200b", "") for element in page.query_selector_all(".opblock-summary-path")}
    assert {"/api/recording", "/api/frames/{frame}/annotations/{track_id}", "/api/tracks/{track_id}/relabel",
            "/api/prefill"} <= paths
    assert len(page.query_selector_all(".opblock")) == 15  # every operation of the API
    assert requests and {urlsplit(url).hostname for url in requests} == {"127.0.0.1"}, requests
    page.close()


def canvas_pixel(tool: Tool, x: float, y: float) -> list[int]:
    """The RGBA of the canvas at image point (x, y)."""
    return tool.page.evaluate(f"""(() => {{
        const canvas = document.getElementById('canvas');
        const [cx, cy] = window.annotator.imageToClient({x}, {y});
        const rect = canvas.getBoundingClientRect();
        const ratio = window.devicePixelRatio || 1;
        return Array.from(canvas.getContext('2d').getImageData(Math.round((cx - rect.left) * ratio),
                                                               Math.round((cy - rect.top) * ratio), 1, 1).data);
    }})()""")


def test_prefill_keeps_clear_of_drawn_ids_and_sides_have_their_colours(chromium, server):
    tool = Tool(chromium, server.url)
    tool.drag((150, 20), (190, 140))  # track 0, where the walkers are not
    tool.saved()
    tool.page.click("#prefill-button")
    assert tool.page.input_value("#dialog-body input[name=offset]") == "1"  # above the ids in use
    tool.page.click("#dialog-ok")
    tool.saved()
    tool.page.wait_for_function("fetch('/api/frames/0/annotations').then(r => r.json()).then(d => d.annotations.length === 3)")
    assert [r["track_id"] for r in tool.page.evaluate("fetch('/api/frames/0/annotations').then(r => r.json())")["annotations"]] == [0, 2, 3]

    # Skeleton for track 0, yaw 0: the left shoulder's dot is blue, the right one's orange; the arrow, along the
    # head-neck bone, is outlined in black over it.
    tool.page.click("#people li[data-track='0']")
    tool.page.keyboard.press("2")
    tool.page.keyboard.press("k")
    layout = [(170, 40), (170, 70), (158, 74), (182, 74), (154, 95), (186, 95), (152, 115), (188, 115)]
    for x, y in layout:
        tool.click(x, y)
    tool.saved()
    tool.page.keyboard.press("f")
    left, right = canvas_pixel(tool, 158, 74), canvas_pixel(tool, 182, 74)
    assert left[:3] == [0x33, 0x99, 0xFF] and right[:3] == [0xFF, 0x66, 0x33], (left, right)
    scale = tool.page.evaluate("window.annotator.state.view.scale")
    beside = canvas_pixel(tool, 170 + 1.8 / scale, 46)  # 1.8 screen px beside the arrow's line, halfway
    assert max(beside[:3]) < 80, beside
    assert tool.errors == []
