"""``make bench``: exact against approximated, compiled against naive, measured side by side.

Every figure is the median of repeated runs after a warm-up, in one invocation;
ratios are taken pair by pair. Writes ``results/bench.json``,
``docs/benchmarks.md`` and ``results/bench_scaling.png``. The sections live in
``runs``, ``deployed``, ``references``, ``engine``, ``observer``, ``laws``, ``friction``,
``identification``, ``recursive``, ``naive``, ``generation`` (measurements) and ``report`` (the page).
"""
from __future__ import annotations

import json
import os
import shutil
import tempfile
from datetime import date
from pathlib import Path


from codegen.plant.config import ROOT

from .common import cpu_model
from .deployed import bench_deployed, bench_targets
from .generation import bench_generation, bench_scaling, plot_scaling
from .naive import bench_naive
from .engine import bench_engine
from .observer import bench_observer
from .laws import bench_laws
from .friction import bench_friction
from .identification import bench_identification
from .recursive import bench_recursive, plot as plot_recursive
from .references import bench_references
from .report import markdown
from .runs import bench_eval, bench_figure, bench_modes, bench_remedies, bench_runs, bench_sweep


def bench(out=ROOT / "results", docs=ROOT / "docs", quick=False):
    """Run every benchmark in this one invocation; write JSON and the Markdown table."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    out, docs = Path(out), Path(docs)
    out.mkdir(parents=True, exist_ok=True)
    docs.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as w:
        work = Path(w)
        res = {"date": date.today().isoformat(), "cpu": cpu_model(), "quick": quick}
        print("controller evaluations ...", flush=True)
        res["eval"] = bench_eval(work, quick)
        print("whole runs ...", flush=True)
        res["runs"] = bench_runs(work, quick)
        print("remedies ...", flush=True)
        res["remedies"] = bench_remedies(work, quick)
        print("deployed controllers ...", flush=True)
        res["deployed"] = bench_deployed(work, quick)
        print("targets (example --bench, single precision, Cortex-M) ...", flush=True)
        res["targets"] = bench_targets(work, quick)
        print("integration modes and sensors ...", flush=True)
        res["modes"] = bench_modes(work, quick)
        print("figures ...", flush=True)
        res["figure"] = bench_figure(work, quick)
        print("desired paths as data ...", flush=True)
        res["references"] = bench_references(work, quick)
        print("the plant as MuJoCo, rendering ...", flush=True)
        res["engine"] = bench_engine(work, quick)
        print("the observer ...", flush=True)
        res["observer"] = bench_observer(work, quick)
        print("adaptive laws ...", flush=True)
        res["laws"] = bench_laws(work, quick)
        print("friction ...", flush=True)
        res["friction"] = bench_friction(work, quick)
        print("matrix-free controllers of URDF arms ...", flush=True)
        res["recursive"] = bench_recursive(work, quick)
        print("excitation design and identification ...", flush=True)
        res["identification"] = bench_identification(work, quick)
        print("sweeps ...", flush=True)
        res["sweep"] = bench_sweep(work, quick)
        print("naive baselines ...", flush=True)
        res["naive"] = bench_naive(res["runs"], quick)
        print("generation ...", flush=True)
        res["generation"] = bench_generation(work, quick)
        print("scaling ...", flush=True)
        res["scaling"] = bench_scaling(work, quick)
    (out / "bench.json").write_text(json.dumps(res, indent=1))
    plot_scaling(res["scaling"], out / "bench_scaling.png")
    plot_recursive(res["recursive"], out / "bench_recursive.png")
    if not quick:
        shutil.copy(out / "bench_scaling.png", docs / "bench_scaling.png")
        shutil.copy(out / "bench_recursive.png", docs / "bench_recursive.png")
    md = markdown(res)
    (docs / "benchmarks.md" if not quick else out / "benchmarks-quick.md").write_text(md)
    print(md)
    return res
