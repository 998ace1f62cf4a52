"""``clothgrasp detect`` on bad input: exit 0 with a result, or exit 2 with one line naming the file.

A seeded sample of the PCD fuzz cases (test/_fuzz.py) goes through
``clothgrasp_ros.cli.main`` in this process (a 30 s alarm per call guards
against hangs) and once through a real ``clothgrasp`` process; then the
start-up errors: missing file, a directory, a non-PCD, a corrupt or
wrong-version model, a YAML with an unknown or out-of-range parameter.
"""

from __future__ import annotations

import collections
import json
import os
import subprocess
import sys

import _fuzz
import numpy as np
import pytest

from clothgrasp_ros import cli

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CALL_SECONDS = 30
MODEL = os.path.join(ROOT, "clothgrasp_ros", "data", "keypart_model.npz")


def run_cli(capsys, argv):
    """(exit status, stdout, stderr) of ``clothgrasp ARGV`` in this process."""
    capsys.readouterr()
    try:
        with _fuzz.alarm_guard(CALL_SECONDS):
            rc = cli.main(argv)
    except SystemExit as exc:  # argparse
        rc = exc.code
    out, err = capsys.readouterr()
    return rc, out, err


def check_one_file(rc, out, err, path):
    """None when the answer is a result (exit 0) or one stderr line naming ``path`` (exit 2)."""
    if "Traceback" in err or "Traceback" in out:
        return f"traceback: {err[-500:]}"
    if rc == 0:
        lines = out.strip().splitlines()
        if err or len(lines) != 1:
            return f"exit 0 but stdout {out!r} stderr {err!r}"
        res = json.loads(lines[0])
        if res["file"] != path or "label" not in res:
            return f"bad JSON {res}"
        if res["label"] is None and not res.get("reason"):
            return "no detection without a reason"
        return None
    if rc == 2:
        lines = err.strip().splitlines()
        if out or len(lines) != 1 or path not in lines[0]:
            return f"exit 2 but stdout {out!r} stderr {err!r}"
        return None
    return f"exit status {rc}: {err!r}"


def fuzz_sample(n=50, seed=3):
    """``n`` cases spread over the fuzz families (seeded), plus every family's first case."""
    cases = _fuzz.synthetic_cases(seed=0)
    by_family = collections.defaultdict(list)
    for c in cases:
        by_family[c[0]].append(c)
    rng = np.random.default_rng(seed)
    picked = [v[0] for v in by_family.values()]
    rest = [c for c in cases if c not in picked]
    picked += [rest[i] for i in rng.choice(len(rest), n - len(picked), replace=False)]
    return picked


@pytest.fixture(scope="module")
def sample_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzz_cli")
    out = []
    for family, name, data in fuzz_sample():
        p = d / f"{family}__{name}.pcd"
        p.write_bytes(data)
        out.append(str(p))
    return out


def test_detect_on_fuzz_files(sample_files, capsys):
    assert len(sample_files) == 50
    failures, status = [], collections.Counter()
    for p in sample_files:
        rc, out, err = run_cli(capsys, ["detect", "--json", p])
        status[rc] += 1
        problem = check_one_file(rc, out, err, p)
        if problem:
            failures.append(f"{os.path.basename(p)}: {problem}")
    assert not failures, "\n".join(failures)
    assert status[0] > 0 and status[2] > 0  # both answers occur in the sample


def test_detect_process_many_files(sample_files, tmp_path):
    """A real process on 12 files: one stderr line per bad file, one JSON line per good one, exit 2."""
    files = sample_files[:12]
    env = dict(os.environ, PYTHONPATH=ROOT, OPENBLAS_NUM_THREADS="1")
    p = subprocess.run(
        [sys.executable, "-m", "clothgrasp_ros.cli", "detect", "--json", *files],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
        cwd=str(tmp_path),
    )
    assert "Traceback" not in p.stderr
    errors = p.stderr.strip().splitlines()
    results = [json.loads(x) for x in p.stdout.strip().splitlines()]
    assert len(errors) + len(results) == len(files)
    named = [next(f for f in files if f in line) for line in errors]
    assert sorted(named + [r["file"] for r in results]) == sorted(files)
    assert p.returncode == (2 if errors else 0)


def _model_variant(tmp_path, name, change):
    z = dict(np.load(MODEL, allow_pickle=False))
    change(z)
    p = tmp_path / name
    np.savez(p, **z)
    return str(p)


def _one_error(capsys, argv, *needles):
    rc, out, err = run_cli(capsys, argv)
    lines = err.strip().splitlines()
    assert rc == 2, (argv, out, err)
    assert len(lines) == 1 and "Traceback" not in err, err
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


def test_detect_bad_paths(tmp_path, capsys):
    _one_error(capsys, ["detect", str(tmp_path / "missing.pcd")], "missing.pcd")
    _one_error(capsys, ["detect", str(tmp_path)], str(tmp_path), "is a directory")
    txt = tmp_path / "notes.txt"
    txt.write_text("hello\n")
    _one_error(capsys, ["detect", str(txt)], str(txt), "not a PCD file")
    fifo = tmp_path / "fifo.pcd"
    os.mkfifo(fifo)  # opening it would block until a writer comes: refused instead
    _one_error(capsys, ["detect", str(fifo)], str(fifo), "not a regular file")
    _one_error(capsys, ["detect", "/dev/zero"], "/dev/zero")
    png = tmp_path / "image.pcd"
    png.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(100))
    _one_error(capsys, ["detect", str(png)], str(png))


@pytest.fixture
def good_pcd(tmp_path):
    p = tmp_path / "good.pcd"
    p.write_bytes(_fuzz.pcd_bytes(_fuzz.synthetic_cloud(np.random.default_rng(0)), "binary"))
    return str(p)


def test_detect_bad_models(tmp_path, good_pcd, capsys):
    def version(z):
        params = json.loads(str(z["params"]))
        params["format_version"] = "clothgrasp-model/999"
        z["params"] = np.array(json.dumps(params))

    def shapes(z):
        z["descriptors"] = z["descriptors"][:, :7]

    def nan(z):
        z["descriptors"] = z["descriptors"].copy()
        z["descriptors"][0, 0] = np.nan

    def missing(z):
        del z["label_names"]

    for name, change, needle in (
        ("version.npz", version, "format version"),
        ("shapes.npz", shapes, "model"),
        ("nan.npz", nan, "model"),
        ("missing.npz", missing, "label_names"),
    ):
        path = _model_variant(tmp_path, name, change)
        _one_error(
            capsys,
            ["detect", "-p", "keypart_detector:=paper", "--model", path, good_pcd],
            path,
            needle,
        )
    corrupt = tmp_path / "corrupt.npz"
    corrupt.write_bytes(open(MODEL, "rb").read()[:5000])
    _one_error(
        capsys,
        ["detect", "-p", "keypart_detector:=paper", "--model", str(corrupt), good_pcd],
        str(corrupt),
    )
    text = tmp_path / "text.npz"
    text.write_text("not a model\n")
    _one_error(
        capsys,
        ["detect", "-p", "keypart_detector:=paper", "--model", str(text), good_pcd],
        str(text),
    )
    _one_error(
        capsys,
        [
            "detect",
            "-p",
            "keypart_detector:=paper",
            "--model",
            str(tmp_path / "none.npz"),
            good_pcd,
        ],
        "none.npz",
    )
    _one_error(
        capsys,
        ["detect", "-p", "keypart_detector:=paper", "--model", str(tmp_path), good_pcd],
        str(tmp_path),
    )


@pytest.mark.parametrize(
    "body, needles",
    [
        (
            "clothgrasp_detector:\n  ros__parameters:\n    entropy_radis_px: 3\n",
            ["entropy_radis_px"],
        ),
        (
            "clothgrasp_detector:\n  ros__parameters:\n    entropy_bins: -5\n",
            ["entropy_bins", "-5"],
        ),
        ("/**:\n  ros__parameters:\n    frangi_alpha: .nan\n", ["frangi_alpha"]),
        (
            "clothgrasp_detector:\n  ros__parameters:\n    max_candidates: many\n",
            ["max_candidates"],
        ),
        ("clothgrasp_detector:\n  ros__parameters:\n    frangi_sigmas: []\n", ["frangi_sigmas"]),
        (
            "clothgrasp_detector:\n  ros__parameters:\n    frangi_sigmas: [1.0, x]\n",
            ["frangi_sigmas"],
        ),
        ("clothgrasp_detector: [1, 2\n", ["YAML"]),
        ("- 1\n- 2\n", []),
        ("clothgrasp_detector:\n  parameters: {}\n", ["ros__parameters"]),
    ],
)
def test_detect_bad_config(tmp_path, good_pcd, capsys, body, needles):
    cfg = tmp_path / "params.yaml"
    cfg.write_text(body)
    _one_error(capsys, ["detect", "--config", str(cfg), good_pcd], str(cfg), *needles)


def test_detect_bad_override(good_pcd, capsys):
    _one_error(capsys, ["detect", "-p", "entropy_bins:=1", good_pcd], "entropy_bins")
    _one_error(capsys, ["detect", "-p", "no_such_param:=1", good_pcd], "no_such_param")
    _one_error(
        capsys,
        ["detect", "--config", "/nonexistent/params.yaml", good_pcd],
        "/nonexistent/params.yaml",
    )


def test_detect_on_every_fuzz_file(tmp_path, capsys):
    """All ~1100 synthetic fuzz files in one ``clothgrasp detect`` call: each file gets exactly one line,
    a JSON result on stdout or an error naming it on stderr; exit 2 (some are bad); no traceback."""
    files = []
    for family, name, data in _fuzz.synthetic_cases(seed=0):
        p = tmp_path / f"{family}__{name}.pcd"
        p.write_bytes(data)
        files.append(str(p))
    capsys.readouterr()
    with _fuzz.alarm_guard(300):
        rc = cli.main(["detect", "--json", *files])
    out, err = capsys.readouterr()
    assert rc == 2 and "Traceback" not in err
    results = [json.loads(x)["file"] for x in out.splitlines()]
    errors = err.splitlines()
    assert len(results) + len(errors) == len(files)
    # every error line names its file (the longest name that matches: some names are
    # prefixes of others)
    named = [max((f for f in files if f in line), key=len, default=None) for line in errors]
    assert None not in named
    assert sorted(results + named) == sorted(files)
