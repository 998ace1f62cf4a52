"""``clothgrasp annotate``'s HTTP API, over a real server on an ephemeral port."""

import base64
import hashlib
import http.client
import json
import socket
import urllib.error
import urllib.request

import cv2
import numpy as np
import pytest
from annotate_helpers import running_server, write_frames

from clothgrasp_ros.annotate.frames import STATE_FILE, FrameStore, simplify_polygon
from clothgrasp_ros.annotate.server import MAX_BODY, AnnotateApp, make_server
from clothgrasp_ros.cli import main
from clothgrasp_ros.io.dataset import list_samples, load_sample, validate_meta


@pytest.fixture(scope="module")
def frames(tmp_path_factory):
    folder = tmp_path_factory.mktemp("frames")
    truth = write_frames(folder)
    return folder, truth


def request(url, method="GET", data=None, headers=None):
    """(status, content type, body bytes); HTTP errors are answers, not exceptions."""
    req = urllib.request.Request(url, data=data, method=method, headers=headers or {})
    try:
        with urllib.request.urlopen(req, timeout=30) as r:
            return r.status, r.headers.get("Content-Type"), r.read()
    except urllib.error.HTTPError as exc:
        return exc.code, exc.headers.get("Content-Type"), exc.read()


def put_json(url, obj):
    data = json.dumps(obj).encode()
    return request(url, "PUT", data, {"Content-Type": "application/json"})


def raw_get(base, path):
    """GET ``path`` exactly as written (urllib would normalise ``..``)."""
    host, port = base[len("http://") :].split(":")
    conn = http.client.HTTPConnection(host, int(port), timeout=30)
    try:
        conn.request("GET", path)
        r = conn.getresponse()
        return r.status, r.read()
    finally:
        conn.close()


def png_b64(mask):
    ok, buf = cv2.imencode(".png", np.where(mask, 255, 0).astype(np.uint8))
    assert ok
    return base64.b64encode(buf.tobytes()).decode()


def labels_body(meta, mask):
    return {
        "class": meta["class"],
        "keypart": {"polygon_uv": meta["keypart"]["polygon_uv"], "visible": True},
        "grasp_points": [{"uv": gp["uv"]} for gp in meta["grasp_points"]],
        "mask_png": png_b64(mask),
    }


def test_listing_images_prefill_and_save(frames, tmp_path):
    folder, truth = frames
    digests = {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in folder.glob("*.pcd")}
    labels = tmp_path / "labels"
    with running_server(folder, labels) as (base, server):
        assert server.server_address[0] == "127.0.0.1"
        status, ctype, body = request(base + "/api/frames")
        assert status == 200 and ctype == "application/json"
        listing = json.loads(body)
        assert [f["name"] for f in listing["frames"]] == ["frame_0", "frame_1", "frame_2"]
        assert listing["frames"][0]["width"] == 160 and listing["frames"][0]["height"] == 120
        [bad] = listing["unreadable"]
        assert bad["file"] == "broken.pcd" and "not a PCD file" in bad["reason"]
        assert listing["progress"] == {"total": 3, "labelled": 0, "skipped": 0}

        for what in ("rgb.png", "depth.png"):
            status, ctype, body = request(f"{base}/api/frame/frame_0/{what}")
            assert status == 200 and ctype == "image/png" and body.startswith(b"\x89PNG")
            img = cv2.imdecode(np.frombuffer(body, np.uint8), cv2.IMREAD_UNCHANGED)
            assert img.shape == (120, 160, 3)

        status, _, body = request(base + "/api/frame/frame_0/prefill")
        assert status == 200
        pre = json.loads(body)
        assert pre["class"] in ("shirt", "tshirt", "pants", None)
        assert len(pre["polygon_uv"]) <= 20 and len(pre["grasp_points"]) <= 2
        mask = cv2.imdecode(np.frombuffer(base64.b64decode(pre["mask_png"]), np.uint8), 0)
        assert mask.shape == (120, 160) and (mask > 127).any()

        assert request(base + "/api/frame/frame_0/labels")[::2] == (200, b"null\n")
        name, meta, gt_mask = truth[0]
        status, _, body = put_json(f"{base}/api/frame/{name}/labels", labels_body(meta, gt_mask))
        assert status == 200, body
        out = json.loads(body)
        assert out["progress"]["labelled"] == 1
        assert set(out["saved"]) == {"json", "mask"}

        # skip one frame, then read the progress back
        status, _, body = put_json(base + "/api/frame/frame_2/skip", {"skipped": True})
        assert status == 200 and json.loads(body)["progress"]["skipped"] == 1
        status, _, body = request(base + "/api/frames")
        assert json.loads(body)["progress"] == {"total": 3, "labelled": 1, "skipped": 1}
        status, _, body = request(base + "/api/frame/frame_0/labels")
        assert status == 200 and json.loads(body)["class"] == meta["class"]

    sample = load_sample(folder / f"{name}.pcd", labels=labels)
    validate_meta(sample.meta)
    assert sample.meta["class"] == meta["class"]
    assert sample.meta["keypart"]["label"] == meta["keypart"]["label"]
    assert sample.meta["annotator"]["tool"] == "clothgrasp annotate"
    assert np.array_equal(sample.mask, gt_mask)
    for gp, want in zip(sample.meta["grasp_points"], meta["grasp_points"]):
        assert np.allclose(gp["uv"], want["uv"], atol=0.01) and gp["visible"] is True
        u, v = (int(round(c)) for c in gp["uv"])
        xyz = sample.cloud.xyz[v, u]
        assert gp["xyz"] is None if np.isnan(xyz).any() else np.allclose(gp["xyz"], xyz, atol=1e-4)
    assert json.loads((labels / STATE_FILE).read_text()) == {"skipped": ["frame_2"]}
    assert list_samples(folder, labels) == [name]  # the state file is no sample
    # the frames are never written
    after = {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in folder.glob("*.pcd")}
    assert after == digests
    assert not list(folder.glob("*.json")) and not list(folder.glob("*_mask.png"))


def test_class_none_and_hidden_parts(frames, tmp_path):
    folder, _ = frames
    store = FrameStore(folder, tmp_path)
    store.save("frame_1", {"class": "none", "grasp_points": [{"uv": [3, 4]}], "mask_png": None})
    meta = load_sample(folder / "frame_1.pcd", labels=tmp_path).meta
    assert meta["keypart"] == {"label": "none", "polygon_uv": [], "visible": False}
    assert meta["grasp_points"] == []
    body = {"class": "pants", "keypart": {"visible": False}, "grasp_points": [{"uv": [80, 60]}]}
    store.save("frame_2", body)
    meta = load_sample(folder / "frame_2.pcd", labels=tmp_path).meta
    assert meta["keypart"] == {"label": "waist", "polygon_uv": [], "visible": False}
    assert len(meta["grasp_points"]) == 1
    assert store.progress() == {"total": 3, "labelled": 2, "skipped": 0}


def test_bad_requests(frames, tmp_path):
    folder, _ = frames
    with running_server(folder, tmp_path) as (base, _):
        url = base + "/api/frame/frame_0/labels"
        status, ctype, body = request(
            url, "PUT", b"{not json", {"Content-Type": "application/json"}
        )
        assert status == 400 and ctype == "application/json"
        assert "not valid JSON" in json.loads(body)["error"]
        for bad, words in (
            ({"class": "sock"}, "'class' must be one of"),
            ({"class": "shirt", "keypart": {"polygon_uv": [[1, 2]], "visible": True}}, "polygon"),
            (
                {
                    "class": "shirt",
                    "keypart": {"visible": False},
                    "grasp_points": [{"uv": [999, 1]}],
                },
                "outside",
            ),
            ({"class": "pants", "keypart": {"visible": False}, "mask_png": "AAAA"}, "mask_png"),
            ([1, 2], "JSON object"),
        ):
            status, _, body = put_json(url, bad)
            assert status == 400 and words in json.loads(body)["error"], (bad, body)
        for path in (
            "/api/frame/..%2F..%2Fetc%2Fpasswd/rgb.png",
            "/api/frame/../../etc/passwd/rgb.png",
            "/api/frame/%2Fetc%2Fpasswd/rgb.png",
            "/api/frame//etc/passwd/rgb.png",
            "/api/frame/broken/rgb.png",
            "/api/frame/nothere/prefill",
            "/api/frame/frame_0/..%2F..%2Fframe_0.pcd",
            "/static/..%2F__init__.py",
            "/static/../frames.py",
            "/../../etc/passwd",
            "/frame_0.pcd",
        ):
            status, body = raw_get(base, path)
            assert status == 404, path
            assert "error" in json.loads(body)
        assert request(base + "/api/frames", "DELETE")[0] == 405
        # too big: refused from Content-Length, before the body is read
        host, port = base[len("http://") :].split(":")
        conn = http.client.HTTPConnection(host, int(port), timeout=30)
        conn.putrequest("PUT", "/api/frame/frame_0/labels")
        conn.putheader("Content-Type", "application/json")
        conn.putheader("Content-Length", str(MAX_BODY + 1))
        conn.endheaders()
        # no body sent: the answer comes from the header alone
        r = conn.getresponse()
        assert r.status == 413 and "over" in json.loads(r.read())["error"]
        conn.close()
        # a DNS-rebinding Host and garbage on the socket do not stop the server
        assert request(base + "/api/frames", headers={"Host": "evil.example:80"})[0] == 403
        with socket.create_connection((host, int(port)), timeout=10) as s:
            s.sendall(b"\x00\x01garbage\r\n\r\n")
            s.recv(1024)
        assert request(base + "/api/frames")[0] == 200
        status, ctype, body = request(base + "/")
        assert status == 200 and ctype.startswith("text/html") and b"app.js" in body


def test_pure_app_and_helpers(frames, tmp_path):
    folder, _ = frames
    app = AnnotateApp(FrameStore(folder, tmp_path))
    assert app.handle("GET", "/api/frames").json()["progress"]["total"] == 3
    assert app.handle("PUT", "/api/frame/frame_0/labels", b"x" * (MAX_BODY + 1)).status == 413
    assert app.handle("PUT", "/api/frame/frame_0/skip", b'{"skipped": 1}').status == 400
    square = [[0, 0], [10, 0], [10, 10], [0, 10]]
    circle = [[50 + 30 * np.cos(t), 50 + 30 * np.sin(t)] for t in np.linspace(0, 6.2, 200)]
    assert len(simplify_polygon(square)) == 4 and 3 <= len(simplify_polygon(circle)) <= 20
    assert simplify_polygon([[0, 0], [1, 1]]) == []
    with pytest.raises(ValueError, match="not a directory"):
        FrameStore(tmp_path / "missing")


def test_default_bind_and_cli_errors(frames, tmp_path, capsys):
    folder, _ = frames
    server = make_server(FrameStore(folder, tmp_path))
    try:
        assert server.server_address[0] == "127.0.0.1"
    finally:
        server.server_close()
    from clothgrasp_ros.cli import build_parser

    args = build_parser().parse_args(["annotate", str(folder)])
    assert args.host == "127.0.0.1" and args.labels is None
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["annotate", str(empty)]) == 2
    assert "no readable PCD frame" in capsys.readouterr().err


def test_labels_then_train_then_evaluate(tmp_path, capsys):
    """Frames labelled through the API feed train --labels and evaluate --labels."""
    folder = tmp_path / "frames"
    truth = write_frames(folder, classes=("shirt", "tshirt", "pants", "shirt"), seed=20, bad=False)
    labels = tmp_path / "labels"
    store = FrameStore(folder, labels)
    for name, meta, mask in truth:
        store.save(name, labels_body(meta, mask))
    model = tmp_path / "model.npz"
    args = ["--dataset", str(folder), "--labels", str(labels), "--quiet"]
    assert main(["train", *args, "--detector", "paper", "--out", str(model)]) == 0
    out = tmp_path / "eval.json"
    assert (
        main(
            [
                "evaluate",
                *args,
                "--model",
                str(model),
                "--json",
                str(out),
                "-p",
                "keypart_detector:=paper",
            ]
        )
        == 0
    )
    result = json.loads(out.read_text())
    assert result["protocol"]["labels"] == str(labels.resolve())
    assert result["protocol"]["test_samples"] == 4
    assert "table1" in result
    assert not list(folder.glob("*.json"))
