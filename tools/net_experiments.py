"""The learned key-part detector's experiments: learning curve, input ablation, final net.

    python tools/net_experiments.py --data DATA --out RUNS [--parallel 2] [--only NAME ...]

``DATA`` holds the datasets (made first when missing, with the commands of
``clothgrasp_ros/data/README.md``): ``phys`` (physics, seed 2026, 1000),
``proc`` (procedural, seed 1, 1000), and the reporting sets ``phys_held``
(physics, seed 7, 100) and ``proc_held`` (procedural, seed 7, 200).  Each
run trains a net (``clothgrasp train --detector net``) on the first N samples
of a training set (folders of links, so that they share the scene cache),
then evaluates it (``clothgrasp evaluate``, at :data:`EVAL_PARAMS`) on the reporting sets and, where
``../shared/realdata`` is, on the real frames.  A run whose files exist is
not run again (an interrupted call resumes).  ``RUNS/summary.json`` and a
Markdown table on stdout: the figures of every run.

Runs (name: training data, channels, epochs):

* ``curve_N`` for N in 100, 250, 500, 1000: the first N physics scenes, all
  channels, 16,000 examples seen (:data:`BUDGET`: 160 epochs of 100 scenes,
  16 of 1000; the learning curve);
* ``depth``, ``depth_normals``, ``depth_colour``: the first 500 physics scenes
  with those channels (with the outline), the same budget (the ablation;
  ``curve_500`` is its "all channels");
* ``mix``: the 1000 physics and the 1000 procedural scenes, all channels,
  20 epochs (the bundled net's recipe).

Training runs on one torch thread, so ``--parallel 2`` trains two at a time on
two cores.  Seeds: the training sets' (2026, 1) are not the reporting sets' (7).

``--tune NET``: the detector's thresholds (``net_region``,
``net_min_confidence``, ``net_min_area_px``) over a grid, evaluated on the
samples of ``phys`` and ``proc`` that training holds out (one in ten, by a
hash of the name: never trained on, and not the reporting sets), written to
``RUNS/tune.json``; the best setting by key parts located plus samples
rejected, both sets together.
"""

import argparse
import concurrent.futures
import json
import os
import pathlib
import subprocess
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
REAL = ROOT.parent / "shared" / "realdata"
LABELS = ROOT / "data" / "realdata_labels"
CLI = [sys.executable, "-m", "clothgrasp_ros.cli"]

DATASETS = {
    "phys": ["--engine", "physics", "--count", "1000", "--seed", "2026", "--jobs", "2"],
    "phys_held": ["--engine", "physics", "--count", "100", "--seed", "7", "--jobs", "2"],
    "proc": ["--count", "1000", "--seed", "1", "--textiles", "0.15", "--hidden", "0.15",
             "--jobs", "2"],
    "proc_held": ["--count", "200", "--seed", "7", "--textiles", "0.15", "--hidden", "0.15"],
}  # fmt: skip

DEPTH = "height,outline"
#: Examples seen by each learning-curve and ablation run (epochs = this / scenes): the same
#: number of gradient steps whatever the number of scenes (15 epochs of 100 scenes, 170
#: steps, learnt no key part: validation key-part IoU 0.002).
BUDGET = 16000
RUNS = {
    **{
        f"curve_{n}": {"data": [("phys", n)], "epochs": BUDGET // n} for n in (100, 250, 500, 1000)
    },
    "depth": {"data": [("phys", 500)], "epochs": BUDGET // 500, "channels": DEPTH},
    "depth_normals": {
        "data": [("phys", 500)],
        "epochs": BUDGET // 500,
        "channels": DEPTH + ",nx,ny,nz",
    },
    "depth_colour": {
        "data": [("phys", 500)],
        "epochs": BUDGET // 500,
        "channels": DEPTH + ",dr,dg,db",
    },
    "mix": {"data": [("phys", 1000), ("proc", 1000)], "epochs": 20},
}


#: The thresholds every run is evaluated at (the first net's; fixed, so that the runs compare:
#: ``--tune`` chooses the shipped ones), beside the threshold-free key-part IoU.
EVAL_PARAMS = [
    "-p",
    "net_region:=class",
    "-p",
    "net_min_confidence:=0.8",
    "-p",
    "net_min_area_px:=400",
]


def subset(data: pathlib.Path, name: str, n: int) -> pathlib.Path:
    """A folder of links to the first ``n`` samples of ``data/name`` (all their files)."""
    src = data / name
    while True:  # a dataset still being made (its JSON is written last): wait for it
        names = sorted(p.stem for p in src.glob("*.json") if not p.name.startswith("."))
        if len(names) >= n:
            break
        print(f"{src}: {len(names)} samples of the {n} wanted, waiting", file=sys.stderr)
        time.sleep(60)
    dst = data / "subsets" / f"{name}_{n}"
    dst.mkdir(parents=True, exist_ok=True)
    for stem in names[:n]:
        for f in src.glob(stem + "*"):
            link = dst / f.name
            if not link.exists():
                link.symlink_to(f.resolve())
    return dst


def run(cmd, log):
    with open(log, "a") as fh:
        fh.write("$ " + " ".join(map(str, cmd)) + "\n")
        fh.flush()
        subprocess.run(list(map(str, cmd)), check=True, stdout=fh, stderr=fh, cwd=ROOT)


def one(name, spec, data, out):
    net = out / f"{name}.onnx"
    log = out / f"{name}.log"
    if not net.exists():
        cmd = CLI + ["train", "--detector", "net", "--out", net, "--epochs", spec["epochs"]]
        for ds, n in spec["data"]:
            cmd += ["--dataset", subset(data, ds, n)]
        if spec.get("channels"):
            cmd += ["--channels", spec["channels"]]
        run(cmd + ["--quiet"], log)
    evaluate(net, name, data, out, log)
    return name


def evaluate(net, name, data, out, log):
    sets = {"phys_held": [data / "phys_held"], "proc_held": [data / "proc_held"]}
    if REAL.is_dir():
        sets["real"] = [REAL, "--labels", LABELS]
    for what, args in sets.items():
        js = out / f"{name}.{what}.json"
        if js.exists():
            continue
        cmd = CLI + ["evaluate", "--dataset", *args, "--model", net, "--json", js]
        run(cmd + ["-p", "keypart_detector:=net", *EVAL_PARAMS], log)


def figures(js: pathlib.Path) -> dict:
    """The figures of one evaluate JSON: located, rejected, recognised."""
    d = json.loads(js.read_text())
    loc = d["localisation"]["rows"]
    rej = d["rejection"]
    t1 = d["table1"]
    return {
        "located": [loc["all"]["located"], loc["all"]["samples"]],
        "rejected": [rej["all"]["rejected"], rej["all"]["samples"]],
        "textiles": [rej["textiles"]["rejected"], rej["textiles"]["samples"]],
        "hidden": [rej["hidden"]["rejected"], rej["hidden"]["samples"]],
        "recognised_pct": {
            k: round(t1[k][k], 1) for k in ("NS", "NTS", "W") if t1.get(k, {}).get(k) is not None
        },
    }


def keypart_iou(net: pathlib.Path, folder, labels=None) -> float:
    """Mean over the key-part classes of the pixel IoU on a set, at the net's resolution.

    Threshold-free (each pixel's most probable class), so nets trained differently
    compare without a threshold chosen for each; the examples come from the training
    cache (:func:`~clothgrasp_ros.perception.keypart.net.training.examples`).
    """
    sys.path.insert(0, str(ROOT))
    import functools

    import numpy as np

    from clothgrasp_ros.io.dataset import list_samples, load_sample
    from clothgrasp_ros.perception.config import GraspDetectorConfig
    from clothgrasp_ros.perception.keypart.net.cache import default_cache_dir
    from clothgrasp_ros.perception.keypart.net.channels import CHANNELS
    from clothgrasp_ros.perception.keypart.net.model import load_net
    from clothgrasp_ros.perception.keypart.net.training import examples

    model = load_net(str(net))
    paths = [os.path.join(folder, n + ".pcd") for n in list_samples(folder, labels)]
    loader = functools.partial(load_sample, labels=labels)
    _, X, Y, _ = examples(
        paths, GraspDetectorConfig(), loader, model.resolution, default_cache_dir()
    )
    pick = [CHANNELS.index(c) for c in model.channels]
    inter, union = np.zeros(3), np.zeros(3)
    for x, y in zip(X, Y):
        arg = model.probabilities(x[pick]).argmax(axis=0)
        for j, k in enumerate((2, 3, 4)):
            inter[j] += np.count_nonzero((arg == k) & (y == k))
            union[j] += np.count_nonzero((arg == k) | (y == k))
    ok = union > 0
    return float((inter[ok] / union[ok]).mean()) if ok.any() else float("nan")


def summary(out: pathlib.Path, names, data=None) -> dict:
    rows = {}
    for name in names:
        rows[name] = {
            what: figures(out / f"{name}.{what}.json")
            for what in ("phys_held", "proc_held", "real")
            if (out / f"{name}.{what}.json").exists()
        }
        net = out / f"{name}.onnx"
        if data is not None and net.exists():
            iou = out / f"{name}.iou.json"
            if not iou.exists():
                sets = {"phys_held": (data / "phys_held", None)}
                if REAL.is_dir():
                    sets["real"] = (REAL, str(LABELS))
                iou.write_text(
                    json.dumps({k: keypart_iou(net, str(f), lab) for k, (f, lab) in sets.items()})
                )
            rows[name]["keypart_iou"] = json.loads(iou.read_text())
    return rows


GRID = [
    (region, conf, area)
    for region in ("class", "keypart")
    for conf in (0.6, 0.7, 0.8)
    for area in (400, 1000, 2000, 3000, 4000, 5000)
]


def tune(net: pathlib.Path, data: pathlib.Path, out: pathlib.Path, parallel: int) -> dict:
    """Evaluate ``net`` on the held-out training samples for every setting of :data:`GRID`."""
    sys.path.insert(0, str(ROOT))
    from clothgrasp_ros.perception.keypart.net.training import _held_out

    sets = {}
    for name in ("phys", "proc"):
        dst = data / "subsets" / f"{name}_heldout"
        dst.mkdir(parents=True, exist_ok=True)
        for p in sorted((data / name).glob("*.pcd")):
            if _held_out(p.stem):
                for f in (data / name).glob(p.stem + "*"):
                    if not (dst / f.name).exists():
                        (dst / f.name).symlink_to(f.resolve())
        sets[name] = dst
    jobs = []
    for region, conf, area in GRID:
        tag = f"{net.stem}.tune.{region}_{conf}_{area}"
        for name, folder in sets.items():
            js = out / f"{tag}.{name}.json"
            cmd = CLI + ["evaluate", "--dataset", folder, "--model", net, "--json", js]
            cmd += ["-p", "keypart_detector:=net", "-p", f"net_region:={region}"]
            cmd += ["-p", f"net_min_confidence:={conf}", "-p", f"net_min_area_px:={area}"]
            jobs.append((js, cmd))
    with concurrent.futures.ThreadPoolExecutor(max(1, parallel)) as pool:
        list(pool.map(lambda j: j[0].exists() or run(j[1], out / "tune.log"), jobs))
    rows = {}
    for region, conf, area in GRID:
        tag = f"{net.stem}.tune.{region}_{conf}_{area}"
        f = {name: figures(out / f"{tag}.{name}.json") for name in sets}
        score = sum(v["located"][0] + v["rejected"][0] for v in f.values())
        rows[f"{region} {conf} {area}"] = {**f, "score": score}
    best = max(rows, key=lambda k: rows[k]["score"])
    result = {"net": str(net), "rows": rows, "best": best}
    (out / "tune.json").write_text(json.dumps(result, indent=1))
    for k, r in rows.items():
        print(
            f"{k}: physics located {frac(r['phys']['located'])} rejected "
            f"{frac(r['phys']['rejected'])}; procedural located {frac(r['proc']['located'])} "
            f"rejected {frac(r['proc']['rejected'])}; score {r['score']}"
        )
    print(f"best: {best}")
    return result


def frac(v):
    return f"{v[0]}/{v[1]}" if v and v[1] else "-"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", required=True, type=pathlib.Path)
    ap.add_argument("--out", required=True, type=pathlib.Path)
    ap.add_argument("--parallel", type=int, default=1)
    ap.add_argument("--only", nargs="*", choices=sorted(RUNS), default=None)
    ap.add_argument("--tune", type=pathlib.Path, metavar="NET", default=None)
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.tune is not None:
        tune(args.tune, args.data, args.out, args.parallel)
        return 0
    for name, synth in DATASETS.items():
        if not (args.data / name).is_dir():
            run(
                CLI + ["synth", "--out", args.data / name, *synth, "--quiet"],
                args.out / "data.log",
            )
    names = args.only or list(RUNS)
    with concurrent.futures.ThreadPoolExecutor(max(1, args.parallel)) as pool:
        futures = [pool.submit(one, n, RUNS[n], args.data, args.out) for n in names]
        for f in concurrent.futures.as_completed(futures):
            print(f"done: {f.result()}", file=sys.stderr)
    rows = summary(args.out, names, args.data)
    (args.out / "summary.json").write_text(json.dumps(rows, indent=1))
    print("| run | physics located | physics rejected | real collars | real textiles "
          "| real hidden | procedural NS / NTS / W % |")  # fmt: skip
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for name, r in rows.items():
        ph, pr, re_ = r.get("phys_held", {}), r.get("proc_held", {}), r.get("real", {})
        rec = pr.get("recognised_pct", {})
        print(
            f"| {name} | {frac(ph.get('located'))} | {frac(ph.get('rejected'))} | "
            f"{frac(re_.get('located'))} | {frac(re_.get('textiles'))} | "
            f"{frac(re_.get('hidden'))} | "
            + " / ".join(str(rec.get(k, "-")) for k in ("NS", "NTS", "W"))
            + " |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
