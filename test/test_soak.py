"""The soak machinery (tools/soak.py over benchmark/graph.py): sampled runs, RSS growth, restart detection."""

import json
import os
import pathlib
import warnings

import pytest
from nodes_fixtures import synth_dir  # noqa: F401  (fixture)
from tool_loader import load_tool

from clothgrasp_ros.benchmark.graph import counter_resets, rss_growth

ROOT = pathlib.Path(__file__).resolve().parents[1]
NODES = ("replay_node", "keypart_node", "wrinkle_node", "grasp_node")


def _soak_module():
    return load_tool("soak")


def _samples(rss_by_t, frames_in=None):
    """Hand-built samples: t_s -> RSS (MiB) of node 'a'; optional frames_in per sample."""
    out = []
    for i, (t, v) in enumerate(sorted(rss_by_t.items())):
        diag = {"a": {"frames_in": frames_in[i]}} if frames_in is not None else {}
        out.append({"t_s": t, "rss_mib": {"a": v}, "diagnostics": diag})
    return out


def test_rss_growth_default_windows_of_a_ten_minute_run():
    # one sample every 10 s over 600 s: 100 MiB in minute 1-2, 104 MiB in the last minute
    rss = {float(t): (100.0 if t < 300 else 104.0) for t in range(0, 601, 10)}
    rss[0.0] = 90.0  # before warm-up: not in a window
    rss[600.0] = 110.0  # one high sample at the end: the median of the last minute ignores it
    g = rss_growth(_samples(rss), "a")
    assert g["warm_window_s"] == [60.0, 120.0] and g["final_window_s"] == [540.0, 600.0]
    assert g["first_mib"] == 90.0 and g["last_mib"] == 110.0 and g["max_mib"] == 110.0
    assert g["warm_mib"] == 100.0 and g["final_mib"] == 104.0
    assert g["growth_percent"] == pytest.approx(4.0)


def test_rss_growth_scaled_and_explicit_windows():
    rss = {0.0: 50.0, 2.0: 60.0, 4.0: 61.0, 6.0: 62.0, 8.0: 63.0}
    # T = 8 s: warm [2, 4), final [6, 8]
    g = rss_growth(_samples(rss), "a")
    assert g["warm_mib"] == 60.0 and g["final_mib"] == 62.5
    assert g["growth_percent"] == pytest.approx(100.0 * 2.5 / 60.0)
    g = rss_growth(_samples(rss), "a", warm_window_s=(0.0, 1.0), final_window_s=0.5)
    assert g["warm_mib"] == 50.0 and g["final_mib"] == 63.0
    assert rss_growth(_samples(rss), "a", warm_window_s=(100.0, 200.0)) is None  # empty window
    assert rss_growth(_samples(rss), "b") is None  # no such node
    assert rss_growth(_samples({0.0: None, 1.0: None}), "a") is None  # the process was gone


def test_counter_resets():
    rss = {float(t): 1.0 for t in range(6)}
    assert counter_resets(_samples(rss, [0, 3, 7, 7, 9, 12]), "a") == 0
    assert counter_resets(_samples(rss, [5, 9, 1, 4, 0, 2]), "a") == 2  # restarted twice
    assert counter_resets(_samples(rss), "a") == 0  # no diagnostics yet


def _report(exit_status=0, alive=True, failure=None, resets=False):
    samples = []
    for i, t in enumerate(range(0, 13)):
        fin = 0 if resets and i == 5 else 10 * i  # restarted before sample 5
        samples.append(
            {
                "t_s": float(t),
                "rss_mib": {n: 100.0 for n in NODES},
                "diagnostics": {n: {"frames_in": fin} for n in NODES},
            }
        )
    nodes = {
        n: {
            "process": n,
            "diagnostics": {"frames_in": "12", "frames_out": "11", "frames_dropped": "1"},
        }
        for n in NODES
    }
    return {
        "samples": samples,
        "nodes": nodes,
        "alive_at_end": {n: alive for n in NODES},
        "exit_status": {n: (exit_status if n == "grasp_node" else 0) for n in NODES},
        "failure": failure,
        "frames_processed": 5,
    }


def test_summarize_verdicts():
    soak = _soak_module()
    s = soak.summarize(_report())
    assert s["passed"] and all(s["checks"].values())
    assert s["nodes"]["grasp_node"]["frames"] == {
        "frames_in": 12,
        "frames_out": 11,
        "frames_dropped": 1,
    }
    assert s["nodes"]["keypart_node"]["rss"]["growth_percent"] == 0.0
    s = soak.summarize(_report(exit_status=1))
    assert not s["passed"] and not s["checks"]["clean_exit"] and s["checks"]["all_alive"]
    s = soak.summarize(_report(alive=False, failure="grasp_node exited with status 1: boom"))
    assert not s["passed"] and not s["checks"]["all_alive"]
    s = soak.summarize(_report(resets=True))
    assert not s["checks"]["no_restart"] and s["nodes"]["replay_node"]["counter_resets"] == 1
    with pytest.raises(ValueError, match="samples"):
        soak.summarize({"nodes": {}})


def test_command_line_checks():
    soak = _soak_module()
    for argv in (["--rate", "0"], ["--duration", "-1"], ["--sample-s", "0"], ["/no/such/frames"]):
        with pytest.raises(SystemExit) as exc:
            soak.main(argv)
        assert exc.value.code == 2


@pytest.mark.ros
def test_short_soak_all_nodes_alive(synth_dir, tmp_path):  # noqa: F811
    """~10 s of the real machinery at 2 Hz: report keys, samples, every node alive and stopped cleanly."""
    pytest.importorskip("rclpy")
    from ros_helpers import only_dds_teardown_hangs

    from clothgrasp_ros.benchmark.graph import run_graph_benchmark

    soak = _soak_module()

    def run():
        return run_graph_benchmark(
            str(synth_dir),
            rate_hz=2.0,
            duration_s=8.0,
            warmup_s=1.0,
            params_file=str(ROOT / "config" / "clothgrasp.yaml"),
            domain_id=int(os.environ["ROS_DOMAIN_ID"]),
            log_dir=str(tmp_path),
            sample_period_s=1.0,
            raise_on_exit=False,
        )

    report = run()
    stuck = only_dds_teardown_hangs(report["exit_status"], report["hung_logs"])
    if report["failure"] is None and stuck:
        # a clean run whose teardown hung in Fast DDS's participant deletion (test_transport's
        # _run_graph): once more; a second hang fails below
        warnings.warn(f"the soak is run once more: {stuck} stuck in destroy_node", stacklevel=1)
        report = run()
    assert report["failure"] is None
    assert report["alive_at_end"] == {n: True for n in NODES}
    # SIGINT: clean stop (a node killed instead would leave its threads' stacks in hung_logs)
    assert report["exit_status"] == {n: 0 for n in NODES}, report["hung_logs"]
    assert report["hung_logs"] == {}
    samples = report["samples"]
    assert len(samples) >= 8 and samples[0]["t_s"] < 1.0 and samples[-1]["t_s"] >= 8.0
    assert all(b["t_s"] > a["t_s"] for a, b in zip(samples, samples[1:]))
    for smp in samples:
        assert set(smp) == {
            "t_s",
            "load_average",
            "rss_mib",
            "cpu_s",
            "diagnostics",
            "frames_sent",
            "frames_processed",
            "latency_ms_median",
        }
        assert set(smp["rss_mib"]) == set(NODES) and all(v > 10 for v in smp["rss_mib"].values())
    assert samples[-1]["frames_sent"] >= samples[0]["frames_sent"]
    assert samples[-1]["frames_processed"] <= samples[-1]["frames_sent"]
    summary = soak.summarize(report)
    for key in ("all_alive", "clean_exit", "no_restart", "frames_processed"):
        assert summary["checks"][key], (key, summary)
    for name in NODES:
        n = summary["nodes"][name]
        assert set(n["rss"]) >= {"first_mib", "warm_mib", "final_mib", "growth_percent"}
        assert n["frames"]["frames_in"] >= 1 and n["counter_resets"] == 0
    assert summary["nodes"]["replay_node"]["frames"]["frames_out"] >= report["frames_sent"]
    text = soak.format_summary(report, summary)
    assert "soak" in text and "growth %" in text
    json.dumps(report)  # the report is plain JSON
