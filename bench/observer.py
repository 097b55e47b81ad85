"""The observer: what it costs per step on top of the controller, in double and in
single precision (the exported example's --bench: the observer, the model's measurements and
the step, against the step alone, side by side), and the Cortex-M4/M7 code size and stack of
the exported controller with it.

``python -m bench.observer`` runs this section alone (prints its figures as JSON)."""
from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from bench.common import _interleaved

SETS = {"full state": None, "link side (q)": ["q"]}


HOST = "-std=c99 -O3 -march=native -ffp-contract=off"     # the host's own flags (no fused multiply-adds)


def _example(d: Path, tag: str, cflags: str | None = None) -> Path:
    """The example of the export ``d`` built with its own flags (-O2, portable) or ``cflags``
    (everything rebuilt), kept as ``example-<tag>``."""
    subprocess.run(["make", "-s", "-B", "example"] + ([f"CFLAGS={cflags}"] if cflags else []), cwd=d, check=True,
                   capture_output=True)
    return Path(shutil.copy(d / "example", d / f"example-{tag}"))


def _example_ns(exe: Path, n: int) -> float:
    """Median ns per sample of the example's --bench over n samples."""
    out = subprocess.run([str(exe), "--bench", str(n)], cwd=exe.parent, check=True, capture_output=True,
                         text=True).stdout
    return float(re.search(r"median (\d+) ns", out).group(1))


def _arm(d: Path, cpu: str) -> dict:
    out = subprocess.run(["make", "-s", cpu], cwd=d, check=True, capture_output=True, text=True).stdout
    text, data = re.search(r"^\s*(\d+)\s+(\d+)\s+\d+\s+\d+\s+\w+\s+\(TOTALS\)", out, re.M).groups()
    stacks = {k: int(v) for k, v in re.findall(r"stack of (\w+): (\d+) bytes", out)}
    observer = sum(int(t) for t in re.findall(r"^\s*(\d+)\s+\d+\s+\d+\s+\d+\s+\w+\s+\S*observer\S*\.o$", out, re.M))
    return {"text": int(text), "data": int(data), "stack": stacks, "observer text": observer}


def bench_observer(work: Path, quick: bool) -> dict:
    """Per plant and precision: median ns per sample of the exported exact adaptive controller
    with and without the observer (every example built first, then timed in interleaved rounds:
    the median of the rounds' medians), and the Cortex builds in single precision."""
    from runtime.standalone.export import export
    plants = ["flexible_tr"] if quick else ["flexible_tr", "panda_elastic"]
    n, rounds = (2000, 1) if quick else (20_000, 5)
    cases, arm = {}, []
    for plant in plants:
        for alg in ("exact",):                 # the observer's cost does not depend on the law
            for precision in ("double", "single"):
                for name, measured in SETS.items():
                    d = export(plant, alg, True, out=work / f"obs_{plant}_{alg}_{precision}_{bool(measured)}",
                               precision=precision, remedies=False,
                               sensors={"measured": measured} if measured else None)
                    key = (plant, alg, precision)
                    cases[key + (name,)] = _example(d, "export")
                    if measured and not quick:
                        cases[key + ("host flags",)] = _example(d, "host", HOST)
                    if shutil.which("arm-none-eabi-gcc") and not quick and precision == "single":
                        for cpu in ("cortex-m4", "cortex-m7"):
                            arm.append({"plant": plant, "algorithm": alg, "precision": precision, "cpu": cpu,
                                        "sensors": name, **_arm(d, cpu)})
    ns = _interleaved({k: (lambda exe=exe: _example_ns(exe, n)) for k, exe in cases.items()}, rounds)
    rows = []
    for key in dict.fromkeys(k[:3] for k in cases):
        r = {k[3]: v for k, v in ns.items() if k[:3] == key}
        rows.append({"plant": key[0], "algorithm": key[1], "precision": key[2], "samples": n, "rounds": rounds,
                     **{f"ns {k}": v for k, v in r.items()}, "ratio": r["link side (q)"] / r["full state"]})
    return {"rows": rows, "arm": arm}


def report(res: dict) -> list[str]:
    """The markdown of this section."""
    L = ["## The observer", "",
         "The exported example's `--bench` (every build timed in five interleaved rounds, at h = 1 ms: the "
         "median of the rounds' medians): ns per sample of the "
         "controller's step with the full state measured, and of the observer (an extended Kalman filter "
         "of the link positions), the model's accelerations (exact algorithm) and the step with the link "
         "side only measured. Plain law (`--no-remedies`). The export's flags (`-O2`, portable); the "
         f"last column the same export built with the host's (`{HOST}`).", "",
         "| plant | algorithm | precision | full state [ns] | link side, with the observer [ns] | ratio | "
         "the observer alone [ns] | link side, host flags [ns] |",
         "|---|---|---|---|---|---|---|---|"]
    for r in res["rows"]:
        host = r.get("ns host flags")
        L.append(f"| {r['plant']} | {r['algorithm']} | {r['precision']} | {r['ns full state']:.0f} | "
                 f"{r['ns link side (q)']:.0f} | {r['ratio']:.1f} | "
                 f"{r['ns link side (q)'] - r['ns full state']:.0f} | {f'{host:.0f}' if host else '-'} |")
    if res["arm"]:
        L += ["", "Cortex-M builds of the same exports (`make cortex-m4`, `make cortex-m7`; -O2 -mthumb): "
              "code (text) and data of the controller library in single precision, the deepest stack "
              "of the step and, with the observer, of the observer's update.", "",
              "| plant | algorithm | precision | cpu | sensors | text [B] | of which the observer's [B] | data [B] | "
              "stack of step [B] | stack of observe [B] |", "|---|---|---|---|---|---|---|---|---|---|"]
        for a in res["arm"]:
            st = a["stack"]
            step = next(v for k, v in st.items() if k.endswith("_step"))
            obs = next((v for k, v in st.items() if k.endswith("_observe")), None)
            L.append(f"| {a['plant']} | {a['algorithm']} | {a['precision']} | {a['cpu']} | {a['sensors']} | "
                     f"{a['text']} | {a.get('observer text') or '-'} | {a['data']} | {step} | "
                     f"{obs if obs is not None else '-'} |")
    return L


if __name__ == "__main__":
    with tempfile.TemporaryDirectory() as w:
        print(json.dumps(bench_observer(Path(w), "--quick" in sys.argv), indent=1))
