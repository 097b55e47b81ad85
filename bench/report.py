"""docs/benchmarks.md from the results, one function per section."""
from __future__ import annotations

from .common import PLAIN_OPS




def _md_runs(res) -> list:
    L = []
    L += ["", "## Whole run: adaptive ACTCRC of the flexible TR-robot, h = 1 ms", "",
          "`simulate()` from its Python call to the result arrays, against the same run in a C "
          "program: into result buffers it allocates per run (as `simulate()` does, so both pay "
          "the first touch of every page) and into buffers reused from the previous run.", "",
          "| algorithm | simulated [s] | simulate() [ms] | C, fresh buffers [ms] | ratio | "
          "C, reused buffers [ms] | ratio |",
          "|---|---|---|---|---|---|---|"]
    for r in res["runs"]:
        L.append(f"| {r['algorithm']} | {r['T']:g} | {1e3 * r['python_s']:.1f} | {1e3 * r['c_loop_s']:.1f} | "
                 f"{r['ratio']:.2f} | {1e3 * r['c_loop_reused_s']:.1f} | "
                 f"{r['ratio_reused']:.2f} |")
    return L


def _md_remedies(res) -> list:
    L = ["", "## What the remedies cost (adaptive, flexible TR-robot, h = 1 ms)", "",
         "The plain variant has no projection, freezing or low-pass; the other is generated with "
         "them and runs with them switched off (the same closed loop to the bit). `simulate()` of "
         "the whole run, interleaved; CasADi operations of the controller and of one sampled step. "
         "Before the remedies existed the plain controller had "
         f"{PLAIN_OPS['exact']} operations (exact) and {PLAIN_OPS['approximated']} (approximated).", "",
         "| algorithm | simulated [s] | plain [ms] | with remedies [ms] | ratio | controller ops plain / with | "
         "step ops plain / with |", "|---|---|---|---|---|---|---|"]
    for r in res.get("remedies", []):
        o = r["ops"]
        L.append(f"| {r['algorithm']} | {r['T']:g} | {1e3 * r['plain_s']:.1f} | {1e3 * r['remedies_s']:.1f} | "
                 f"{r['remedies_s'] / r['plain_s']:.2f} | {o['plain']['ctrl']} / {o['remedies']['ctrl']} | "
                 f"{o['plain']['step']} / {o['remedies']['step']} |")
    return L


def _md_deployed(res) -> list:
    L = []
    L += ["", "## Deployed controller (the exported C of `actcrc export`, flexible TR-robot, adaptive)", "",
          "`step`: one call of the exported `*_step` (packing, checks, the law, clipping, Euler "
          "step of its states); `law`: the generated law it wraps, alone; `sampled ctrl`: the "
          "simulator's controller, which also computes the ideal measurements. Closed loops over "
          "the same run: the exported example's loop (ideal sensor, step, plant RK4; no output), "
          "the simulator's sampled C loop, and `simulate(mode=\"deployed\")`.", "",
          "| algorithm | step [ns] | law [ns] | step / law | sampled ctrl [ns] | "
          "example loop [ms] | sampled C loop [ms] | simulate deployed [ms] |",
          "|---|---|---|---|---|---|---|---|"]
    for r in res["deployed"]:
        L.append(f"| {r['algorithm']} | {r['step']:.0f} | {r['law']:.0f} | {r['step_over_law']:.2f} | "
                 f"{r['sampled_ctrl']:.0f} | {1e3 * r['example_loop']:.1f} | "
                 f"{1e3 * r['runtime_sampled_loop']:.1f} | {1e3 * r['runtime_deployed']:.1f} |")
    return L


def _md_targets(res) -> list:
    t = res.get("targets")
    if not t:
        return []
    law = {r["algorithm"]: r["law"] for r in res.get("deployed", [])}
    L = ["", "## The exported controller on its targets (flexible TR-robot, adaptive)", "",
         "`./example --bench`: each call of `step` timed over the closed loop (1e5 samples at 1 ms; "
         "host), beside the law inside it (`law`, the deployed section's). Steady error: max |q_ld - q_l| "
         "over the last 10 s of the example's closed loop (float controller, double plant for the "
         "single build); estimate error: max relative |p_hat - p| at T.", "",
         "| algorithm | precision | step median [ns] | step max [ns] | law [ns] | steady error | estimate error |",
         "|---|---|---|---|---|---|---|"]
    for r in t["example"]:
        L.append(f"| {r['algorithm']} | {r['precision']} | {r['median_ns']:.0f} | {r['max_ns']:.0f} | "
                 f"{law.get(r['algorithm'], float('nan')):.0f} | {r['steady']:.2e} | {r['p_err']:.2e} |")
    by = {(r["algorithm"], r["precision"]): r for r in t["example"]}
    for alg in ("exact", "approximated"):
        if (alg, "double") in by and (alg, "single") in by:
            L.append(f"\nSingle precision, {alg}: steady error {by[alg, 'single']['steady'] / by[alg, 'double']['steady']:.3f} "
                     "times the double build's.")
    if t["arm"]:
        L += ["", "### Cortex-M builds (`make cortex-m4`, `make cortex-m7` of `actcrc export --no-remedies`; -O2 -mthumb)", "",
              "Code and data of the controller library (`arm-none-eabi-size`), stack depth of init and step "
              "summed along the call tree (`-fcallgraph-info=su`; libgcc's soft-float helpers and libm "
              "counted 0). A Cortex-M4F has no double-precision FPU: its double build calls soft-float.", "",
              "| plant | algorithm | precision | processor | code [bytes] | data [bytes] | stack init [bytes] | stack step [bytes] |",
              "|---|---|---|---|---|---|---|---|"]
        for r in t["arm"]:
            L.append(f"| {r['plant']} | {r['algorithm']} | {r['precision']} | {r['cpu']} | {r['text']} | {r['data']} | "
                     f"{r['stack_init']} | {r['stack_step']} |")
    return L


def _md_modes(res) -> list:
    L = []
    L += ["", "## Integration modes and sensors (adaptive, flexible TR-robot, 60 s)", "",
          "`simulate()` wall time, medians of interleaved rounds; error: max |q_l - q_l,ref| over "
          "the run against a variable-step run at rtol 1e-11 (exact algorithm). The sampled mode's "
          "error is the held input's, not the integrator's.", "",
          "| case | wall [ms] | / sampled | error vs reference [m or rad] | accepted steps |",
          "|---|---|---|---|---|"]
    base = next(r["wall_s"] for r in res["modes"] if r["case"].startswith("sampled"))
    dep = next(r["wall_s"] for r in res["modes"] if r["case"] == "deployed approximated")
    for r in res["modes"]:
        deployed = r["case"].startswith("deployed")
        rel = f"{r['wall_s'] / dep:.2f} (of deployed)" if deployed else f"{r['wall_s'] / base:.2f}"
        err = "" if r["error"] is None else f"{r['error']:.1e}"
        L.append(f"| {r['case']} | {1e3 * r['wall_s']:.1f} | {rel} | {err} | {r['steps'] or ''} |")
    return L


def _md_figure(res) -> list:
    L = []
    fg = res["figure"]
    L += ["", "## The figure of a run", "",
          f"`Run.plot(path)` of a {fg['T']:g} s adaptive run (five panels, PNG at 100 dpi; the CLI "
          f"draws one per run unless `--no-plot`): {fg['seconds']:.2f} s."]
    return L


def _md_sweeps(res) -> list:
    L = []
    sw = res["sweep"]
    L += ["", f"## Sweeps on Dask ({sw['runs']} Monte Carlo runs of the 10 s adaptive case, local cluster)", "",
          "Wall time of `run_sweep` on a running local cluster whose workers have loaded the library "
          "(cluster start-up, about 2 s, not included), against one plain `simulate()` of the same case.", "",
          "| simulate() [ms] | 1 worker [s] | per run [ms] | per run / simulate() | "
          "2 workers [s] | speed-up |", "|---|---|---|---|---|---|",
          f"| {1e3 * sw['simulate_s']:.1f} | {sw['workers_1_s']:.2f} | {1e3 * sw['per_run_1_s']:.1f} | "
          f"{sw['per_run_over_simulate']:.2f} | {sw['workers_2_s']:.2f} | {sw['speedup_2']:.2f} |"]
    return L


def _md_naive(res) -> list:
    L = []
    nv = res["naive"]
    L += ["", f"## Against the naive baseline (SymPy lambdified to `math`, stepped from Python; "
          f"measured over {nv['simulated_s']:g} s of simulated time)", "",
          f"Naive fixed-step RK4: {nv['naive_rk4_s_per_sim_s']:.2f} s per simulated second; "
          f"naive solve_ivp (RK45, rtol 1e-8): {nv['naive_solve_ivp_s_per_sim_s']:.2f} s per simulated second.", "",
          "| project variant | speed-up over naive RK4 | over naive solve_ivp |", "|---|---|---|"]
    for k, v in nv["speedups"].items():
        L.append(f"| {k} | {v['over_rk4']:.0f} | {v['over_solve_ivp']:.0f} |")
    return L


def _md_generation(res) -> list:
    L = []
    g = res["generation"]
    L += ["", "## Generation (flexible TR-robot, all variants)", "",
          f"Cold: {g['cold_s']:.2f} s (derive {g['cold_parts_s'].get('derive_s', 0):.2f} s, generate C "
          f"{g['cold_parts_s'].get('codegen_s', 0):.2f} s, compile {g['cold_parts_s'].get('compile_s', 0):.2f} s); "
          f"rerun with nothing changed: {1e3 * g['unchanged_s']:.1f} ms.", "",
          "| gcc flags | compile [s] | exact adaptive controller [ns / call] |", "|---|---|---|"]
    for k, v in g["levels"].items():
        L.append(f"| {k} | {v['compile_s']:.2f} | {v['eval_ns']:.0f} |")
    if "panda" in g:
        pg = g["panda"]
        L += ["", "The elastic Panda's cold build, the old way (every file at -O2, no object reuse) against "
              "the new (files over 500 kB at -O1, objects reused by content), in this run:", "",
              "| build | total [s] | compile [s] |", "|---|---|---|",
              f"| old: -O2, no reuse | {pg['old_s']:.1f} | {pg['old_compile_s']:.1f} |",
              f"| new: -O1 over 500 kB | {pg['new_s']:.1f} | {pg['new_compile_s']:.1f} |",
              f"| its remedies library next (plant objects reused) | {pg['remedies_s']:.1f} | |",
              f"| rebuilt after a generator change that leaves its C alone | {pg['rebuild_cached_s']:.1f} | |"]
    first = next((r for r in res["eval"] if r["variant"] == "exact_adaptive"), None)
    if first and "-O2" in g["levels"]:
        a, b = first["ns"], g["levels"]["-O2"]["eval_ns"]
        L.append(f"\nThe -O2 row and the exact adaptive row of the first table time the same function "
                 f"in the same run: {a:.0f} against {b:.0f} ns ({abs(a - b) / min(a, b) * 100:.0f} % "
                 "apart), a measure of this shared machine's run-to-run spread.")
    return L


def _md_scaling(res) -> list:
    L = []
    L += ["", "## Scaling: planar chains of n links, all joints elastic, under gravity (exact adaptive)", "",
          "| n | derive [s] | generate C [s] | compile [s] | total [s] | operations | ns / call |",
          "|---|---|---|---|---|---|---|"]
    for r in res["scaling"]:
        L.append(f"| {r['n']} | {r['derive_s']:.2f} | {r['codegen_s']:.2f} | {r['compile_s']:.2f} | "
                 f"{r['total_s']:.2f} | {r['ops']} | {r['eval_ns']:.0f} |")
    fit = res["scaling"][-1].get("fit")
    if fit:
        L.append(f"\nFitted growth from n = 2 on: operations ~ n^{fit['ops']:.2f}, evaluation time ~ "
                 f"n^{fit['eval_ns']:.2f}, generation time ~ n^{fit['total_s']:.2f}.")
        last = res["scaling"][-1]
        first = res["scaling"][1]
        L += ["", f"Generation for n = {last['n']}: {last['total_s']:.0f} s; operations grow as "
              f"n^{fit['ops']:.2f}.", "",
              "Where the cost comes from as n grows: H and C have n^2 entries, each a sum over up to "
              "n bodies, and C needs n^3 Christoffel terms; the controller evaluates the law, its "
              "elastic-row solution q_mr and that solution's first and second time derivatives. "
              "The derivatives are taken by CasADi's forward-mode AD (jtimes), which costs a "
              "constant factor per order, so operations follow the size of H and C (about n^3). "
              "An earlier version differentiated the SymPy expressions: at n = 6 that gave 46269 "
              "operations instead of 29052, and 92 s instead of about 1 s for the derivation of "
              "the chain (measured during development, not by this run). At n = "
              f"{last['n']} the generation time splits into derivation {last['derive_s']:.0f} s "
              f"(SymPy: Lagrange's equations and the regressor), C generation {last['codegen_s']:.0f} s "
              f"and gcc {last['compile_s']:.0f} s. The time per operation rises from "
              f"{first['eval_ns'] / first['ops']:.2f} ns (n = {first['n']}) to "
              f"{last['eval_ns'] / last['ops']:.2f} ns (n = {last['n']}), so evaluation time grows "
              "faster than the operation count; a likely cause (not verified) is code size: the "
              "straight-line C of the large controllers is megabytes, more than the instruction "
              "caches hold."]
    L += ["", "![scaling](bench_scaling.png)", ""]
    return L


def _md_references(res) -> list:
    rf = res.get("references")
    if not rf:
        return []
    return ["", "## The desired path as data (elastic Panda, pick-and-place waypoints)", "",
            "| quantity | measured |", "|---|---|",
            f"| C evaluator of the table, 7 joints x 5 derivatives [ns / sample] | {rf['evaluator_ns']:.0f} |",
            f"| {rf['T']:g} s run, compiled loop: table / expression | {rf['loop_table_over_expression']:.3f} "
            f"({rf['table_loop_s']:.3f} s / {rf['expression_loop_s']:.3f} s) |",
            f"| the same, whole `simulate` call: table / expression | {rf['table_over_expression']:.3f} "
            f"({rf['table_run_s']:.3f} s / {rf['expression_run_s']:.3f} s) |",
            f"| a new waypoint file to the prepared run (library cached) [s] | {rf['waypoints_to_prepared_s']:.3f} |",
            f"| ... to the first run done ({rf['first_run_T']:g} s simulated) [s] | "
            f"{rf['waypoints_to_first_run_done_s']:.3f} |",
            "", f"The path: {rf['segments']} degree-9 segments through 4 waypoints, {rf['duration_s']:.3f} s; "
            "the expression run follows the plant file's own path. A new path on the table library "
            "builds nothing (before it: a rebuild of the Panda's library, see Generation)."]


def _md_engine(res) -> list:
    en = res.get("engine")
    if not en:
        return []
    L = ["", f"## The plant as MuJoCo ({en['plant']}, exact adaptive ACTCRC deployed, {en['T']:g} s at "
         f"{1 / en['h']:g} Hz)", "",
         "| engine (per controller sample) | run [s] | x real time | engine alone [s] | controller and loop [s] "
         "| engine share | max link difference from the model's run [rad] |",
         "|---|---|---|---|---|---|---|"]
    for k, (name, e) in enumerate(en["cases"].items()):
        L.append(f"| {name} | {e['run_s']:.3f} | {e['realtime']:.1f} | {e['engine_s']:.3f} | "
                 f"{e['controller_and_loop_s']:.3f} | {100 * e['engine_share']:.0f} % | {e['max_link_difference']:.1e} |")
    r = en["render"]
    L += [f"| the same run on the model (its RK4) | {en['model_run_s']:.3f} | {en['T'] / en['model_run_s']:.1f} "
          "| | | | |", "",
          f"Rendering at 640x480 (MuJoCo offscreen, EGL; {r['frames']} frames): {r['render_fps']:.1f} frames/s "
          f"rendered, {r['mp4_fps']:.1f} frames/s into an MP4 file (encoding included).", "",
          "Engine alone: the same number of engine steps through MuJoCo's Python binding, the loop's "
          "reads included; controller and loop: the rest of the run (the compiled controller, the "
          "deployed loop and its callback into Python)."]
    return L


def markdown(res) -> str:
    """The benchmark page (docs/benchmarks.md) of one invocation's results."""
    L = ["# Benchmarks", "", f"Measured {res['date']} on {res['cpu']} (2 cores, shared), in one "
         "invocation of `make bench`; medians after a warm-up (controller timings: medians of "
         "interleaved rounds); ratios pair by pair."
         + (" QUICK MODE (tests): tiny repetitions, not representative." if res["quick"] else ""), "",
         "## Controller evaluation (compiled C, timing loop in C, -O2)", "",
         "| controller | ns / call | CasADi operations | ns / op |",
         "|---|---|---|---|"]
    for r in res["eval"]:
        L.append(f"| {r['label']} ({r['plant']}) | {r['ns']:.0f} | {r['ops']} | {r['ns_per_op']:.2f} |")
    L.append("\nOperations: CasADi's instruction count of the generated controller function "
             "(`Function.n_instructions`, assignments included).")
    L += _md_runs(res)
    L += _md_remedies(res)
    L += _md_deployed(res)
    L += _md_targets(res)
    L += _md_modes(res)
    L += _md_figure(res)
    L += _md_references(res)
    L += _md_engine(res)
    if res.get("observer"):
        from .observer import report as observer_report
        L += [""] + observer_report(res["observer"])
    if res.get("laws"):
        from .laws import report as laws_report
        L += [""] + laws_report(res["laws"])
    if res.get("friction"):
        from .friction import report as friction_report
        L += [""] + friction_report(res["friction"])
    if res.get("identification"):
        from .identification import report as identification_report
        L += [""] + identification_report(res["identification"])
    if res.get("recursive"):
        from .recursive import report as recursive_report
        L += [""] + recursive_report(res["recursive"])
    L += _md_sweeps(res)
    L += _md_naive(res)
    L += _md_generation(res)
    L += _md_scaling(res)
    return "\n".join(L)
