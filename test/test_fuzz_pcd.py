"""Fuzzing the PCD reader: every mutated file gives a cloud or a ValueError naming the file.

Seeded and bounded: ~1100 synthetic cases and ~1200 made from 32 x 24 crops of
real frames, each read under a 2 s alarm (a hang guard, not a speed test) and
``tracemalloc`` (peak allocation far below any size the header claims).  The
huge claims are also read in a child process whose address space is limited,
so an allocation of the claimed size would fail there even if tracemalloc
missed it.

Run: ``python -m pytest -q test/test_fuzz_pcd.py`` (families: ``-k truncated``...).
"""

from __future__ import annotations

import collections
import os
import subprocess
import sys
import textwrap
import tracemalloc
import warnings

import _fuzz
import numpy as np
import pytest

from clothgrasp_ros.io.pcd import read_pcd
from clothgrasp_ros.types import OrganizedCloud

#: Largest allocation a case may make (bytes): the files are < 10 kB (one is 2 MiB
#: of header garbage).
PEAK_LIMIT = 16 << 20
#: Hang guard per case (seconds), the bound docs/robustness.md states.
CASE_SECONDS = 2.0


def check_case(path) -> str | None:
    """Read one file; None when it ends in a cloud or a ValueError naming the file, else what went wrong."""
    path = str(path)
    tracemalloc.start()
    problem = None
    try:
        with _fuzz.alarm_guard(CASE_SECONDS), warnings.catch_warnings():
            warnings.simplefilter(
                "error", RuntimeWarning
            )  # no numpy warnings for bad input either
            cloud = read_pcd(path)
    except ValueError as exc:
        if path not in str(exc):
            problem = f"ValueError not naming the file: {exc}"
        elif "\n" in str(exc):
            problem = f"ValueError of several lines: {exc!r}"
    except _fuzz.Hang:
        problem = f"no answer within {CASE_SECONDS} s"
    except Exception as exc:  # noqa: BLE001 - the point of the test
        problem = f"{type(exc).__name__}: {exc}"
    else:
        if not isinstance(cloud, OrganizedCloud):
            problem = f"returned {type(cloud).__name__}"
        elif cloud.xyz.dtype != np.float32 or cloud.xyz.ndim != 3:
            problem = f"xyz {cloud.xyz.dtype} {cloud.xyz.shape}"
    finally:
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    if problem is None and peak > PEAK_LIMIT:
        problem = f"allocated {peak} bytes (limit {PEAK_LIMIT})"
    return problem


def write_cases(folder, cases):
    """Write the cases as files; [(family, path)]."""
    out = []
    for family, name, data in cases:
        p = os.path.join(folder, f"{family}__{name}.pcd")
        with open(p, "wb") as f:
            f.write(data)
        out.append((family, p))
    return out


def _run_all(paths):
    failures, outcome = [], collections.Counter()
    for family, p in paths:
        problem = check_case(p)
        if problem is not None:
            failures.append(f"{os.path.basename(p)}: {problem}")
        outcome[family] += 1
    return failures, outcome


@pytest.fixture(scope="module")
def synthetic_files(tmp_path_factory):
    return write_cases(tmp_path_factory.mktemp("fuzz_syn"), _fuzz.synthetic_cases(seed=0))


@pytest.fixture(scope="module")
def real_files(realdata, tmp_path_factory):
    bases = _fuzz.crop_real(realdata, count=3)
    return write_cases(tmp_path_factory.mktemp("fuzz_real"), _fuzz.all_cases(bases, seed=1))


def test_case_counts(synthetic_files):
    counts = collections.Counter(f for f, _ in synthetic_files)
    assert sum(counts.values()) >= 500
    for family in (
        "truncated",
        "header_flip",
        "fields",
        "size_mismatch",
        "huge",
        "compressed",
        "byte_flip",
        "garbage",
        "specials",
        "valid",
    ):
        assert counts[family] >= 7, family
    assert len({p for _, p in synthetic_files}) == len(synthetic_files)  # distinct names


FAMILIES = (
    "truncated",
    "header_flip",
    "fields",
    "size_mismatch",
    "huge",
    "compressed",
    "byte_flip",
    "garbage",
    "specials",
)


@pytest.mark.parametrize("family", FAMILIES)
def test_synthetic_family(synthetic_files, family):
    failures, outcome = _run_all([(f, p) for f, p in synthetic_files if f == family])
    assert outcome[family] > 0
    assert not failures, "\n".join(failures[:20])


@pytest.mark.realdata
def test_real_crops(real_files):
    assert len(real_files) >= 500
    failures, _ = _run_all(real_files)
    assert not failures, "\n".join(failures[:20])


def test_valid_and_specials_read_back_exactly(tmp_path):
    """The unmutated files and the NaN/Inf clouds are clouds equal to what was written."""
    rng = np.random.default_rng(0)
    clouds = [("syn", _fuzz.synthetic_cloud(rng))] + _fuzz.special_clouds()
    for name, cloud in clouds:
        for enc in _fuzz.ENCODINGS:
            p = tmp_path / f"{name}_{enc}.pcd"
            p.write_bytes(_fuzz.pcd_bytes(cloud, enc))
            assert read_pcd(p) == cloud, (name, enc)


def test_truncations_are_errors(synthetic_files):
    """A file cut anywhere before its last byte is never taken for a cloud (except a cut ascii last line)."""
    for family, p in synthetic_files:
        if family != "truncated" or "ascii" in p:
            continue
        with pytest.raises(ValueError, match=r".*"):
            read_pcd(p)


def test_huge_claims_under_address_space_limit(synthetic_files, tmp_path):
    """In a child whose address space is capped at +512 MiB, every huge claim is a ValueError (no MemoryError)."""
    listing = tmp_path / "huge.txt"
    listing.write_text(
        "\n".join(p for f, p in synthetic_files if f in ("huge", "compressed", "size_mismatch"))
    )
    code = textwrap.dedent(f"""
        import resource, sys
        from clothgrasp_ros.io.pcd import read_pcd
        with open('/proc/self/status') as f:
            vm = next(int(l.split()[1]) for l in f if l.startswith('VmSize')) * 1024
        resource.setrlimit(resource.RLIMIT_AS, (vm + (512 << 20), resource.RLIM_INFINITY))
        bad = 0
        for p in open({str(listing)!r}).read().split():
            try:
                read_pcd(p)
            except ValueError as exc:
                if p not in str(exc):
                    bad += 1; print('UNNAMED', p, exc)
            except BaseException as exc:
                bad += 1; print('FAIL', p, type(exc).__name__, exc)
        print('DONE', bad)
    """)
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
        cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().endswith("DONE 0"), out.stdout[-2000:]


def test_alarm_guard_fires_and_restores_the_outer_timer():
    import signal
    import time

    fired = []
    old = signal.signal(signal.SIGALRM, lambda *a: fired.append(1))
    signal.setitimer(signal.ITIMER_REAL, 50.0)
    try:
        with pytest.raises(_fuzz.Hang):
            with _fuzz.alarm_guard(0.05):
                time.sleep(5)
        remaining, _ = signal.getitimer(signal.ITIMER_REAL)
        assert 0 < remaining <= 50.0  # the outer (pytest-timeout's) timer runs again
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    assert not fired
