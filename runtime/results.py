"""Run files: self-describing compressed NPZ (arrays, names and the run's metadata), CSV.

A saved run holds what a fresh :class:`runtime.simulate.Run` holds (its layout, the
library's description, every number), so :func:`load_run` gives back a ``Run`` with the
same fields and methods (``plot()``; ``excitation()`` while its library exists)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np


def metadata(run) -> dict:
    """Everything that says what a run was: plant, variant, mode, step, length, every number."""
    return {"plant": run.plant, "algorithm": run.algorithm, "adaptive": run.adaptive,
            "mode": run.mode, "h": run.h, "T": run.T, "params": run.params,
            "plant_params": run.plant_params,
            "gains": {k: list(map(float, v)) for k, v in run.gains.items()},
            "saturation": run.saturation, "p_true": run.p_true.tolist(),
            "estimates": list(run.meta.get("p", [])), "fingerprint": run.meta.get("fingerprint"),
            "wall_time_s": run.wall_time, "step_stats": run.stats, "p_model": run.p_model.tolist(),
            "p_hat0": run.p_hat[0].tolist() if run.adaptive and len(run.t) else None,
            "variant": run.variant, "lib_dir": run.lib_dir,
            "theta": None if run.theta is None else [float(v) for v in run.theta],
            "signature": run.meta["variants"][run.variant]["signature"] if run.variant in
            run.meta.get("variants", {}) else None,
            "library": {k: run.meta[k] for k in _LIBRARY_KEYS if k in run.meta}}


# what of the library's meta.json a run needs (layout of links and estimates, names)
_LIBRARY_KEYS = ("plant", "coordinates", "links", "motors", "inputs", "parameters", "p", "transmissions",
                 "fingerprint", "trajectory", "varying", "parameterization", "units")


def save_run(run, path, csv=False) -> list[Path]:
    """Write ``path`` (.npz) and, with ``csv``, the same path with .csv; returns the files."""
    path = Path(path)
    np.savez_compressed(path, t=run.t, x=run.x, u=run.u, y=run.y,
                        state_names=np.array(run.state_names), input_names=np.array(run.input_names),
                        y_names=np.array(run.y_names), estimate_names=np.array(run.meta.get("p", [])),
                        metadata=np.array(json.dumps(metadata(run), sort_keys=True)),
                        **({"steps": run.steps} if run.steps is not None else {}))
    out = [path]
    if csv:
        c = path.with_suffix(".csv")
        header = ",".join(["t"] + run.state_names + run.input_names)
        np.savetxt(c, np.column_stack([run.t, run.x, run.u]), delimiter=",", header=header,
                   comments="", fmt="%.17g")
        out.append(c)
    return out


def load_run(path):
    """The saved run at ``path`` as a :class:`runtime.simulate.Run` (same fields and methods
    as a fresh one; ``run.metadata`` is the saved metadata)."""
    from .signature import Signature
    from .simulate import Run
    from codegen.errors import ConfigError
    try:
        with np.load(path) as z:
            d = {k: z[k] for k in z.files}
        m = json.loads(str(d["metadata"]))
    except (OSError, ValueError, KeyError) as exc:
        raise ConfigError(f"{path}: not a saved run ({exc})") from None
    if m.get("signature") is None:
        raise ConfigError(f"{path}: saved by an older version (no layout); simulate it again")
    meta = {**m["library"], "variants": {m["variant"]: {"signature": m["signature"]}}}
    theta = None if m.get("theta") is None else np.array(m["theta"])
    run = Run(m["plant"], m["algorithm"], m["adaptive"], m["mode"], m["h"], d["t"], d["x"], d["u"],
              d["y"], Signature(m["variant"], m["signature"]), np.array(m["p_true"]),
              np.array(m["p_model"]), m["wall_time_s"], meta, m["params"], m["plant_params"],
              m["gains"], m["saturation"], m["lib_dir"],
              m["variant"], theta, d.get("steps"), m["step_stats"])
    return run
