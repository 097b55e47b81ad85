"""The benchmark runs and writes its table (quick mode; no timing is asserted)."""
import json

import pytest

from bench.benchmark import bench
from bench.naive import Naive

pytestmark = pytest.mark.slow     # the whole benchmark in quick mode (make test-fast skips it)


def test_bench_runs_and_writes_json_and_markdown(tmp_path):
    res = bench(out=tmp_path / "results", docs=tmp_path / "docs", quick=True)
    data = json.loads((tmp_path / "results" / "bench.json").read_text())
    assert data["cpu"] and data["date"] and data["quick"] is True
    assert {r["variant"] for r in data["eval"]} >= {"exact_fixed", "exact_adaptive", "approximated_adaptive"}
    assert all(r["ns"] > 0 and r["ops"] > 0 for r in data["eval"])
    assert [r["n"] for r in data["scaling"]] == [1, 2]
    md = (tmp_path / "results" / "benchmarks-quick.md").read_text()
    for heading in ("Controller evaluation", "Whole run", "Integration modes", "naive baseline",
                    "Generation", "Scaling", "Matrix-free controllers", "energy path against the recursive",
                    "## Friction"):
        assert heading in md
    modes = {r["case"]: r for r in data["modes"]}
    # the variable mode's error follows its tolerance (against the rtol 1e-11 reference)
    assert modes["variable, rtol = 1e-9"]["error"] < 1e-2 * modes["variable, rtol = 1e-6"]["error"]
    assert (tmp_path / "results" / "bench_scaling.png").stat().st_size > 5000
    assert res["generation"]["unchanged_s"] < res["generation"]["cold_s"]
    fr = data["friction"]
    assert [(r["compensation"], r["ops"] > 0) for r in fr["controllers"]] == [("adaptive", True)]
    assert fr["controllers"][0]["ops_ratio"] > 1.0          # the estimates' rates are more code
    assert fr["substeps"][0]["substeps"] == 1 and fr["substeps"][0]["ns_auto"] > 0


def test_naive_baseline_computes_the_same_run():
    """The baseline is a fair comparison: it simulates the same closed loop."""
    import numpy as np
    import runtime
    naive = Naive("flexible_tr", "exact", True)
    X = naive.rk4(0.05, 1e-3)
    r = runtime.simulate("flexible_tr", "exact", True, T=0.05, h=1e-3)
    assert np.allclose(X, r.x, rtol=1e-9, atol=1e-9)
