"""The options and output buffers each compiled loop mode takes (see `Library.run`)."""
from __future__ import annotations

import math

import numpy as np

from codegen.plant.config import ConfigError
from codegen.derive.names import PLANT_BLOCKS, UPDATES, mode as mode_of

from .prepare import Prepared
from .spec import SimOptions


STEP_RECORD = 1 << 20        # accepted step sizes a variable-step run keeps (the first ones)


def mode_options(s: Prepared, opts: SimOptions, h: float, x0=None, N: int = 0, substeps=None):
    """(opt, out, observer record) of the compiled loop of ``opts.mode`` (see Library.run);
    ``substeps``: the plant's RK4 substeps per sample (`runtime.simulation.substeps`)."""
    m = float(substeps or 1)
    if mode_of(opts.mode).variable_step:
        hmax = math.inf if opts.max_step is None else opts.max_step
        per_stage = 1.0 if opts.differences == "stage" else 0.0
        opt = np.array([opts.rtol, opts.atol, hmax, min(h, hmax), float(opts.max_steps), per_stage])
        return opt, np.zeros(5 + min(opts.max_steps, STEP_RECORD)), None
    if mode_of(opts.mode).deployed:
        from .sensors import no_observer, observed, options
        obs = (s.lib.meta["variants"][s.name].get("deployed") or {}).get("observer")
        sensors, update = opts.sensors, UPDATES[opts.update or "euler"]
        if sensors is None or not isinstance(sensors, dict) or sensors.get("measured") is None:
            if isinstance(sensors, dict) and "observer" in sensors:
                raise ConfigError("sensors: observer options need a sensor set (sensors['measured'])")
            opt, ring = options(sensors, s.lib.meta, s.variant.capabilities["takes_measurements"])
            return np.r_[opt, update, m, no_observer(s.lib.meta, obs)], np.zeros(ring), None
        if not obs:
            raise ConfigError(f"{s.spec.plant} {s.name}: sensors['measured'] needs the observer's library "
                              "(simulate(..., sensors=...) chooses it; a prepared run: RunSpec(observer=True))")
        opt, _ = options({k: sensors[k] for k in ("seed", "delay") if k in sensors}, s.lib.meta,
                         s.variant.capabilities["takes_measurements"])
        tail, nys, record, algebraic = observed(sensors, s.lib, obs, list(s.signature.x.blocks),
                                                x0, h, N, nominal_plant(s))
        nm = (opt.size - 3) // 2
        ring = (int(opt[2]) + 1) * max(nm, nys)
        return (np.r_[opt, update, m, tail], np.zeros(ring + record),
                (ring, 2 * len(s.lib.meta["coordinates"]), algebraic))
    return np.array([m]), None, None


def nominal_plant(s: Prepared) -> np.ndarray:
    """The plant blocks of theta at the controller's nominal parameters, without variation: the
    model an observer predicts with."""
    out = []
    for b, names in ((b, s.signature.theta.blocks[b].names) for b in PLANT_BLOCKS
                     if b in s.signature.theta.blocks):
        out += ([float(s.params[n]) for n in names] if b == "plant" else
                list(s.signature.theta.get(s.theta, "friction_model")) if b == "friction" else [0.0] * len(names))
    return np.array(out)
