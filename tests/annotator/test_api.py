"""The REST contract through TestClient: images, rows, optimistic concurrency (409), validation (422), limits and
guards, track operations, prefill, undo/redo."""

from __future__ import annotations

import math

import pytest
from fastapi.testclient import TestClient

from annotator.app import AnnotatorConfig, create_app
from detta_studio.recording.reader import Recording
from tests.annotator.recordings import FRAMES, HEIGHT, WIDTH, joints_payload, walker_boxes

BOX = [40.0, 60.0, 40.0, 120.0]


def put(client, frame, track, payload, who="a"):
    return client.put(f"/api/frames/{frame}/annotations/{track}", json=payload, headers={"X-Detta-Client": who})


def test_recording_info_and_image_bytes_come_straight_from_the_mcap(client, recording_path):
    info = client.get("/api/recording").json()
    assert (info["frames"], info["width"], info["height"], info["fps"]) == (FRAMES, WIDTH, HEIGHT, 10.0)
    assert info["annotated"]["rows"] == 0 and info["prefill_sources"] == ["gt"]
    with Recording(recording_path) as recording:
        expected = [recording.encoded_image(m, s, c)[0] for _, s, c, m in recording.raw_images()]
    for frame in (0, 17, FRAMES - 1):
        response = client.get(f"/api/frames/{frame}/image")
        assert response.status_code == 200 and response.headers["content-type"] == "image/jpeg"
        assert response.content == expected[frame]
    cached = client.get(f"/api/frames/3/image?rec={info['fingerprint']}")
    assert "immutable" in cached.headers["cache-control"]
    assert client.get(f"/api/frames/{FRAMES}/image").status_code == 404


def test_put_get_and_the_409_path_between_two_tabs(client):
    created = put(client, 4, 1, {"box": BOX, "head_yaw_deg": 90.0}, "tab-a")
    assert created.status_code == 200
    row = created.json()
    assert row["version"] > 0 and row["head_yaw_deg"] == 90.0 and row["source"] == "manual"
    assert client.get("/api/frames/4/annotations").json()["annotations"] == [row]

    # Tab B saw the same version and saves first; tab A's save with the old version is refused with the current row.
    b = put(client, 4, 1, {"box": BOX, "head_yaw_deg": 180.0, "version": row["version"]}, "tab-b")
    assert b.status_code == 200 and b.json()["version"] > row["version"]
    stale = put(client, 4, 1, {"box": BOX, "head_yaw_deg": -90.0, "version": row["version"]}, "tab-a")
    assert stale.status_code == 409
    assert stale.json()["current"] == b.json()
    assert client.get("/api/frames/4/annotations").json()["annotations"][0]["head_yaw_deg"] == 180.0

    # Creating a row that exists (version null) is a conflict too, and so is deleting with a stale version.
    assert put(client, 4, 1, {"box": BOX}).status_code == 409
    assert client.delete(f"/api/frames/4/annotations/1?version={row['version']}").status_code == 409
    deleted = client.delete(f"/api/frames/4/annotations/1?version={b.json()['version']}")
    assert deleted.status_code == 200 and deleted.json()["deleted"]["head_yaw_deg"] == 180.0
    # After a delete, the old version never matches again, not even once the row is re-created.
    recreated = put(client, 4, 1, {"box": BOX})
    assert recreated.status_code == 200
    assert put(client, 4, 1, {"box": BOX, "version": b.json()["version"]}).status_code == 409


def test_joints_are_stored_with_their_visibility_codes(client):
    joints = joints_payload(BOX, occluded=5)
    row = put(client, 0, 3, {"box": BOX, "joints": joints}).json()
    assert row["joints"] == [[x, y, v] for x, y, v in joints]
    assert [j[2] for j in row["joints"]] == [2, 2, 2, 2, 2, 1, 2, 2]
    # Unlabelled joints are written as (0, 0); all unlabelled means no skeleton.
    joints[7] = [12.0, 13.0, 0]
    assert put(client, 0, 3, {"box": BOX, "joints": joints, "version": row["version"]}).json()["joints"][7] == [0.0, 0.0, 0]
    none = put(client, 0, 4, {"box": BOX, "joints": [[0, 0, 0]] * 8}).json()
    assert none["joints"] is None


@pytest.mark.parametrize("payload, field", [
    ({"box": BOX, "joints": [[10, 10, 2]] * 7}, ["body", "joints"]),  # wrong count
    ({"box": BOX, "joints": [[10, 10, 2]] * 7 + [[WIDTH + 1, 10, 2]]}, ["body", "joints", 7]),  # outside the image
    ({"box": BOX, "joints": [[10, 10, 2]] * 7 + [[10, -0.5, 1]]}, ["body", "joints", 7]),
    ({"box": BOX, "joints": [[10, 10, 3]] * 8}, ["body", "joints", 0, 2]),  # bad visibility code
    ({"box": [1, 2, 3]}, ["body", "box"]),
    ({"box": [1, 2, 0, 4]}, ["body", "box", 2]),  # zero width
    ({"box": [WIDTH + 5, 2, 10, 10]}, ["body", "box"]),  # entirely outside
    ({"box": BOX, "head_yaw_deg": 181}, ["body", "head_yaw_deg"]),
    ({"box": BOX, "head_yaw_deg": "90"}, ["body", "head_yaw_deg"]),
    ({"box": BOX, "keyframe": 1}, ["body", "keyframe"]),
    ({"box": BOX, "colour": "red"}, ["body", "colour"]),
    ({"box": BOX, "version": -1}, ["body", "version"]),
])
def test_bad_payloads_get_422_naming_the_field(client, payload, field):
    response = put(client, 0, 1, payload)
    assert response.status_code == 422
    locations = [error["loc"][: len(field)] for error in response.json()["detail"]]
    assert field in locations, response.json()
    assert client.get("/api/frames/0/annotations").json()["annotations"] == []


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity"])
def test_non_finite_numbers_are_refused(client, literal):
    body = f'{{"box": [1, {literal}, 30, 40]}}'.encode()
    response = client.put("/api/frames/0/annotations/1", content=body, headers={"content-type": "application/json"})
    assert response.status_code == 422
    assert response.json()["detail"][0]["loc"] == ["body", "box", 1]


def test_bad_places_and_bodies(client, make_client, tmp_path):
    assert put(client, FRAMES, 1, {"box": BOX}).status_code == 404
    assert put(client, -1, 1, {"box": BOX}).status_code == 422
    assert put(client, 0, -3, {"box": BOX}).status_code == 422
    assert put(client, 0, 2**53, {"box": BOX}).status_code == 422
    text = client.put("/api/frames/0/annotations/1", content=b'{"box": [1, 2, 3, 4]}', headers={"content-type": "text/plain"})
    assert text.status_code == 422
    small = make_client(db=tmp_path / "small.sqlite", max_body_bytes=150)
    big = {"box": BOX, "joints": joints_payload(BOX)}
    assert put(small, 0, 1, big).status_code == 413
    assert put(small, 0, 1, {"box": BOX}).status_code == 200


def test_only_the_recording_and_the_ui_files_are_served(client):
    assert client.get("/").status_code == 200 and "annotator" in client.get("/").text
    assert client.get("/static/js/main.js").headers["content-type"].startswith("text/javascript")
    for path in ["/static/../annotator/app.py", "/static/%2e%2e/annotator/app.py", "/static/..%2fpyproject.toml",
                 "/static//etc/passwd", "/static/js/../../README.md", "/api/frames/..%2f..%2fetc/image"]:
        response = client.get(path)
        assert response.status_code in (404, 422), path
        assert "DetTA Studio" not in response.text and "root:" not in response.text
    assert client.get("/openapi.json").json()["info"]["title"] == "DetTA annotator"


def test_host_and_origin_guards(client):
    # The TestClient's server is http://127.0.0.1 (port 80): Host must name a loopback name and that port.
    for host in ["127.0.0.1", "localhost:80", "LOCALHOST", "[::1]:80"]:
        assert client.get("/api/recording", headers={"host": host}).status_code == 200, host
    for host in ["attacker.example", "127.0.0.1:80.evil.com", "localhost:99999", "localhost:8766", "127.0.0.1:",
                 "127.0.0.1:80:80", "user@127.0.0.1", "::1", ""]:
        refused = client.get("/api/recording", headers={"host": host})
        assert refused.status_code == 400 and "is not served here" in refused.json()["detail"], host
    for origin in ["http://attacker.example", "https://127.0.0.1", "https://127.0.0.1:80", "http://127.0.0.1:8766",
                   "http://127.0.0.1:80.evil.com", "null", "127.0.0.1"]:
        foreign = client.put("/api/frames/0/annotations/1", json={"box": BOX}, headers={"origin": origin})
        assert foreign.status_code == 403, origin
    assert client.get("/api/frames/0/annotations").json()["annotations"] == []
    for origin in ["http://127.0.0.1", "http://127.0.0.1:80", "HTTP://127.0.0.1"]:
        same = client.put("/api/frames/0/annotations/1", json={"box": BOX, "version": None}, headers={"origin": origin})
        assert same.status_code in (200, 409), origin
    assert client.get("/api/frames/0/annotations").json()["annotations"][0]["track_id"] == 1


def test_the_schema_documents_what_the_server_answers(client):
    spec = client.get("/openapi.json").json()
    operations = {(method.upper(), path): op for path, item in spec["paths"].items() for method, op in item.items()}
    # A body that is not UTF-8: 400, documented on every operation (the Host guard answers 400 everywhere too).
    latin = client.put("/api/frames/0/annotations/1", content='{"box": [1, 2, 3, 4], "x": "é"}'.encode("latin-1"),
                       headers={"content-type": "application/json"})
    assert latin.status_code == 400
    assert all("400" in op["responses"] for op in operations.values())
    # A method the path does not have: 405 naming every method it has.
    wrong = client.post("/api/frames/0/annotations/1", json={"box": BOX})
    assert wrong.status_code == 405 and set(wrong.headers["allow"].split(", ")) == {"PUT", "DELETE"}
    assert set(client.patch("/api/tracks/1").headers["allow"].split(", ")) == {"DELETE"}
    # Writes document the Origin refusal (403) and the body limit (413); the rules beyond the schema are in the 422s.
    put_row = operations[("PUT", "/api/frames/{frame}/annotations/{track_id}")]
    assert {"403", "413", "409", "404", "422"} <= set(put_row["responses"])
    assert "outside the image" in put_row["responses"]["422"]["description"]
    assert "own id" in operations[("POST", "/api/tracks/{track_id}/relabel")]["responses"]["422"]["description"]
    assert "id_offset" in operations[("POST", "/api/prefill")]["responses"]["422"]["description"]
    assert "2000 frames" in operations[("GET", "/api/annotations")]["responses"]["422"]["description"]
    box = spec["components"]["schemas"]["AnnotationIn"]["properties"]["box"]
    assert "x < width" in box["description"]
    # JSON Schema's integers include 5.0: so does the server (and never "5" nor true).
    assert put(client, 0, 2, {"box": BOX, "version": None}).status_code == 200
    relabel = client.post("/api/tracks/2/relabel", json={"to_track_id": 7.0, "first": 0.0})
    assert relabel.status_code == 200 and relabel.json()["frames"] == [0]
    for bad in ["7", True, 7.5]:
        assert client.post("/api/tracks/7/relabel", json={"to_track_id": bad}).status_code == 422, bad
    # A range starting past the end is empty, not an error.
    assert client.get(f"/api/annotations?first={FRAMES + 5}").json()["annotations"] == []


def test_range_of_frames_and_track_rows(client):
    for frame in (2, 3, 9):
        put(client, frame, 5, {"box": BOX})
    assert [r["frame"] for r in client.get("/api/annotations?first=3&last=9").json()["annotations"]] == [3, 9]
    assert [r["frame"] for r in client.get("/api/tracks/5/annotations").json()["annotations"]] == [2, 3, 9]
    assert client.get("/api/annotations?first=5&last=2").status_code == 422
    progress = client.get("/api/tracks").json()
    assert progress["tracks"][0] | {"track_id": 5, "frames": 3, "first_frame": 2, "last_frame": 9} == progress["tracks"][0]
    assert progress["next_track_id"] == 6


def test_change_id_split_and_merge(client):
    for frame in range(6):
        put(client, frame, 1, {"box": BOX})
    put(client, 8, 2, {"box": BOX})
    one = client.post("/api/tracks/1/relabel", json={"to_track_id": 9, "first": 2, "last": 2}).json()
    assert one["frames"] == [2] and client.get("/api/frames/2/annotations").json()["annotations"][0]["track_id"] == 9
    split = client.post("/api/tracks/1/relabel", json={"to_track_id": 3, "first": 4}).json()
    assert split["frames"] == [4, 5]
    assert [r["frame"] for r in client.get("/api/tracks/1/annotations").json()["annotations"]] == [0, 1, 3]
    # Merging into a track with a box in the same frame is refused, naming the frames.
    put(client, 3, 2, {"box": BOX})
    refused = client.post("/api/tracks/1/relabel", json={"to_track_id": 2})
    assert refused.status_code == 409 and refused.json()["frames"] == [3]
    client.delete(f"/api/frames/3/annotations/2?version={client.get('/api/frames/3/annotations').json()['annotations'][1]['version']}")
    merged = client.post("/api/tracks/1/relabel", json={"to_track_id": 2})
    assert merged.status_code == 200
    assert [r["frame"] for r in client.get("/api/tracks/2/annotations").json()["annotations"]] == [0, 1, 3, 8]
    assert client.post("/api/tracks/2/relabel", json={"to_track_id": 2}).status_code == 422
    assert client.post("/api/tracks/2/relabel", json={"to_track_id": 5, "last": 2**64}).status_code == 422  # found by the fuzzer


def test_linear_interpolation_between_keyframes(client):
    start, end = [10.0, 20.0, 30.0, 60.0], [50.0, 40.0, 30.0, 60.0]
    put(client, 0, 1, {"box": start, "head_yaw_deg": 170.0, "joints": joints_payload(start)})
    put(client, 4, 1, {"box": end, "head_yaw_deg": -170.0, "joints": joints_payload(end, occluded=2)})
    result = client.post("/api/tracks/1/interpolate", json={"method": "linear"}).json()
    assert result["frames"] == [1, 2, 3]
    middle = client.get("/api/frames/2/annotations").json()["annotations"][0]
    assert middle["box"] == pytest.approx([30.0, 30.0, 30.0, 60.0])
    assert abs(abs(middle["head_yaw_deg"]) - 180.0) < 1e-9  # the short way round, through 180
    assert middle["keyframe"] is False and middle["source"] == "interpolated"
    assert [j[2] for j in middle["joints"]] == [2, 2, 1, 2, 2, 2, 2, 2]
    # Interpolating again changes nothing; it never overwrites keyframes.
    assert client.post("/api/tracks/1/interpolate", json={}).json()["action"] == 0
    assert client.get("/api/frames/0/annotations").json()["annotations"][0]["box"] == start
    assert client.post("/api/tracks/1/interpolate", json={"method": "cubic"}).status_code == 422
    # The g-h filter: between just two keyframes neither pass has a velocity yet, so it is the linear fill (nothing
    # changes); with a third keyframe the passes carry velocities into the gaps and replace the fill (not keyframes).
    assert client.get("/api/recording").json()["interpolation_methods"] == ["linear", "gh"]
    assert client.post("/api/tracks/1/interpolate", json={"method": "gh"}).json()["action"] == 0
    put(client, 8, 1, {"box": [50.0, 80.0, 30.0, 60.0]})
    assert client.post("/api/tracks/1/interpolate", json={"method": "gh"}).json()["frames"] == [1, 2, 3, 5, 6, 7]
    filtered = client.get("/api/frames/2/annotations").json()["annotations"][0]
    assert filtered["box"] != pytest.approx([30.0, 30.0, 30.0, 60.0]) and filtered["source"] == "interpolated"
    assert client.get("/api/frames/4/annotations").json()["annotations"][0]["box"] == end


def test_prefill_from_ground_truth_and_from_results(make_client, results_path, tmp_path):
    client = make_client(results=results_path)
    assert client.get("/api/recording").json()["prefill_sources"] == ["gt", "results"]
    gt = client.post("/api/prefill", json={"source": "gt"}).json()
    assert gt["changed"] == 2 * FRAMES and gt["skipped"] == 0
    first = client.get("/api/frames/0/annotations").json()["annotations"]
    assert [(r["track_id"], r["box"], r["ignore"], r["keyframe"]) for r in first] == [
        (1, walker_boxes(0)[0].tolist(), False, True), (2, walker_boxes(0)[1].tolist(), True, True)]
    again = client.post("/api/prefill", json={"source": "gt", "id_offset": 0}).json()
    assert again["changed"] == 0 and again["skipped"] == 2 * FRAMES

    results = client.post("/api/prefill", json={"source": "results", "id_offset": 100}).json()
    assert results["changed"] == FRAMES  # track 8 is tentative: left out
    row = [r for r in client.get("/api/frames/5/annotations").json()["annotations"] if r["track_id"] == 107][0]
    assert row["head_yaw_deg"] == pytest.approx(90.0) and row["keyframe"] is False and row["source"] == "prefill"
    assert [j[2] for j in row["joints"]] == [2, 2, 2, 2, 2, 2, 1, 0]
    assert make_client(db=tmp_path / "other.sqlite").post("/api/prefill", json={"source": "results"}).status_code == 404
    # A results MCAP holds the frames too: annotating it directly offers its own results (and the copied truth).
    own = TestClient(create_app(AnnotatorConfig(recording=results_path, db=tmp_path / "own.sqlite")), base_url="http://127.0.0.1")
    assert own.get("/api/recording").json()["prefill_sources"] == ["gt", "results"]
    assert own.post("/api/prefill", json={"source": "results"}).json()["changed"] == FRAMES
    own.app.state.close()
    assert client.post("/api/prefill", json={"source": "gt", "id_offset": 2**53}).status_code == 422


def test_undo_and_redo_per_client_with_conflicts(client):
    a = {"X-Detta-Client": "tab-a"}
    first = put(client, 1, 1, {"box": BOX}, "tab-a").json()
    second = put(client, 1, 1, {"box": BOX, "head_yaw_deg": 45.0, "version": first["version"]}, "tab-a").json()
    put(client, 2, 2, {"box": BOX}, "tab-b")
    undone = client.post("/api/undo", headers=a).json()
    assert undone["frames"] == [1]
    assert client.get("/api/frames/1/annotations").json()["annotations"][0]["head_yaw_deg"] is None
    assert client.get("/api/frames/2/annotations").json()["annotations"] != []  # tab B's edit is not tab A's to undo
    redone = client.post("/api/redo", headers=a).json()
    assert redone["action"] > 0
    current = client.get("/api/frames/1/annotations").json()["annotations"][0]
    assert current["head_yaw_deg"] == 45.0 and current["version"] > second["version"]
    assert client.post("/api/redo", headers=a).json()["action"] == 0

    # Tab B edits the row after tab A's edit: tab A may no longer undo it (409 with the row as it is now).
    put(client, 1, 1, {"box": BOX, "head_yaw_deg": -45.0, "version": current["version"]}, "tab-b")
    conflict = client.post("/api/undo", headers=a)
    assert conflict.status_code == 409
    assert conflict.json()["rows"][0]["head_yaw_deg"] == -45.0 and conflict.json()["frames"] == [1]
    assert client.post("/api/undo", headers={"X-Detta-Client": "bad client!"}).status_code == 422
    log = client.get("/api/actions?limit=3").json()["actions"]
    assert [entry["kind"] for entry in log] == ["edit", "redo", "undo"]


def test_delete_track_and_undo_it(client):
    for frame in range(4):
        put(client, frame, 6, {"box": BOX})
    assert client.delete("/api/tracks/6?first=1&last=2").json()["frames"] == [1, 2]
    assert [r["frame"] for r in client.get("/api/tracks/6/annotations").json()["annotations"]] == [0, 3]
    client.post("/api/undo")
    assert len(client.get("/api/tracks/6/annotations").json()["annotations"]) == 4


def test_every_edit_is_on_disk_when_the_call_returns(make_client, tmp_path):
    db = tmp_path / "durable.sqlite"
    writer = make_client(db=db)
    row = put(writer, 7, 1, {"box": BOX, "head_yaw_deg": 12.5}).json()
    reader = make_client(db=db)  # a second app on the same file sees it at once, no save step
    assert reader.get("/api/frames/7/annotations").json()["annotations"] == [row]
    assert not math.isnan(row["head_yaw_deg"])


def test_prefill_by_default_keeps_clear_of_the_ids_in_use(client):
    put(client, 0, 1, {"box": BOX})  # hand-drawn track 1; the ground truth has tracks 1 and 2
    result = client.post("/api/prefill", json={"source": "gt"}).json()
    assert result["changed"] == 2 * FRAMES and result["skipped"] == 0 and "ids +2" in result["label"]
    first = client.get("/api/frames/0/annotations").json()["annotations"]
    assert [(r["track_id"], r["source"]) for r in first] == [(1, "manual"), (3, "import"), (4, "import")]
