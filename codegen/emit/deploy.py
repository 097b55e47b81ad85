"""The deployable C of a controller variant: ``deploy/<variant>/`` of a library.

For each variant of an elastic or rigid plant: the discrete controller (init, step,
parameter and state structs; the exact algorithm takes measured link accelerations and
jerks), the plant model for simulating it (RK4 step, ideal measurements) and the
library's ``deployed`` loop over them. The same files are compiled into the library
(``simulate(mode="deployed")``) and copied by ``actcrc export`` (with defaults, example,
Makefile and README), so what is simulated is what is deployed.
"""
from __future__ import annotations

import os
from math import factorial
from pathlib import Path

import casadi as ca

from codegen.derive.reference import CAP, DEGREE_1, ORDERS, table_size
from codegen.emit.csource import c_prefix, render
from codegen.emit.reference import external
from codegen.emit.translate import program_function
from codegen.derive.names import PLANT_BLOCKS, algorithm


_DOC = {"ctrl": "model parameter the controller knows", "model": "the fixed controller's model value",
        "Lambda": "Lambda of link {n} [1/s]", "kappa": "kappa of coordinate {n} (force or torque per velocity)",
        "Gamma": "adaptation gain of {n}_hat", "Gamma_friction": "adaptation gain of the friction estimate {n}_hat",
        "traj": "desired-trajectory parameter {n}",
        "sigma": "sigma-modification gain of {n}_hat [1/s]", "nu": "e-modification gain of {n}_hat",
        "eps_e": "smoothing of |ed_r| in the e-modification", "p_prior": "prior value of {n} the modification pulls to",
        "umax": "limit of |{n}| (HUGE_VAL: none)", "p_hat0": "initial estimate of {n} (read by init)",
        "plant": "true plant parameter {n}", "friction": "true plant friction {n}",
        "friction_model": "friction the law cancels, {n} (coulomb [N or Nm], viscous, velocity_scale)", "vary_amp": "relative amplitude of the variation of {n}",
        "vary_omega": "frequency of the variation of {n} [rad/s]",
        "vary_change": "change of {n} by a step or ramp (added, in its unit)",
        "vary_at": "time the step or ramp of {n} starts [s]",
        "vary_over": "duration of the ramp of {n} [s] (0: a step)",
        "p_min": "lower bound of {n}_hat (projection; -HUGE_VAL: none)",
        "p_max": "upper bound of {n}_hat (projection; HUGE_VAL: none)",
        "freeze": "nonzero: hold the estimates while an input is clipped",
        "lowpass": "time constant of the low-pass on the differences [s] (0: none)",
        "update": "update of the own states: 0 Euler, 1 Adams-Bashforth 2",
        "R": "weight of link {n}'s prediction error (composite and least squares)",
        "lambda_f": "bandwidth of the prediction filter [rad/s] (at most pi / h)",
        "lambda_0": "forgetting rate of least squares [1/s] (>= 0)",
        "k_0": "bound of |P|_F in least squares (above |diag(Gamma)|_F)"}


# the libm functions CasADi's generated code may call, and their float parameters
FLOAT_MATH = [(f, "float") for f in ("sin", "cos", "tan", "asin", "acos", "atan", "sinh", "cosh", "tanh",
                                      "asinh", "acosh", "atanh", "exp", "expm1", "log", "log1p", "log10",
                                      "sqrt", "cbrt", "fabs", "floor", "ceil", "erf", "erfc", "round",
                                      "trunc")] + \
    [(f, "float, float") for f in ("pow", "atan2", "fmin", "fmax", "fmod", "copysign", "hypot",
                                   "remainder")]


def field(block: str, name: str) -> str:
    """C field name of a parameter element: model parameters by name, the rest prefixed."""
    return name if block in ("ctrl", "model", "plant") else f"{block}_{name}"


def _doc(block, name):
    return _DOC[block].format(n=name)


class DeployedVariant:
    """Names and layouts of one variant's deployable C."""

    def __init__(self, plant: str, vname: str, d, cprog, dprog, pprog, observer: bool = False):
        self.plant, self.vname, self.d = plant, vname, d
        self.P = f"{plant}_{vname}"
        self.M = c_prefix(self.P)
        # reads qdd_l, q3_l (the model-based variant computes them)
        self.exact = algorithm(d.v.algorithm).takes_measurements(d.m.elastic, d.v.measurement)
        self.cprog, self.dprog, self.pprog = cprog, dprog, pprog
        # the library's observer of what the robot measures (issue 32; codegen.emit.observer)
        self.observer = observer
        if self.observer:
            from codegen.derive.observer import SENSORS, plant_model, plant_sensors, sensor_names
            self.sprog, self.mprog = plant_sensors(d), plant_model(d)
            names = sensor_names(d.L, d.M)
            self.sensor_groups = [(g, names[g]) for g in SENSORS]
        self.sig_full = {k: v for k, v in cprog.signature.items()}
        self.sig = dprog.signature

    def functions(self):
        """(controller CasADi functions, plant CasADi functions)."""
        P = self.P
        dctrl = program_function(f"{P}_dctrl", self.dprog, ["t", "x", "z", "meas", "theta", "h"],
                                 ["u", "y", "z_next", "xc_dot"])
        plant = [program_function(f"{P}_plant_dyn", self.pprog, ["t", "q", "qd", "u", "pp"], ["qdd"])]
        if self.exact:
            plant.append(program_function(f"{P}_sense", self.cprog, ["t", "x", "z", "theta", "h"],
                                          ["meas"]))
        if self.observer and self.exact:   # the model's qdd_l, q3_l at the observed state
            return [dctrl, program_function(f"{P}_nominal_sense", self.cprog, ["t", "x", "z", "theta", "h"],
                                            ["meas"])], plant
        return [dctrl], plant

    # -- layouts ------------------------------------------------------------------------
    def _blocks(self, vec, sig=None):
        off, out = 0, []
        for block, names in (sig or self.sig)[vec]:
            out.append((block, names, off))
            off += len(names)
        return out

    def param_rows(self):
        """(block, element, field) of the params struct, in the deployed theta's order (+ p_hat0,
        + update: the rule that advances the own states)."""
        rows = [(b, n, field(b, n)) for b, names, _ in self._blocks("theta") if b != "ref" for n in names]
        if self.d.v.adaptive:
            rows += [("p_hat0", s.name, f"p_hat0_{s.name}") for s in self.d.p]
        return rows + [("update", "update", "update")]

    def own_state(self):
        """(x block, element name, offset in x) of the controller's own states."""
        return [(b, n, off + i) for b, names, off in self._blocks("x") if b not in ("q", "qd")
                for i, n in enumerate(names)]

    def memory(self):
        return [n for _, names, _ in self._blocks("z") for n in names]

    # -- sources: the templates of templates/deploy/ over these values ---------------------
    def common(self):
        d, m = self.d, self.d.m
        return dict(P=self.P, M=self.M, plant=self.plant, variant=self.vname, exact=self.exact,
                    observer=self.observer, nys=self.n_sensors(), no=2 * len(m.coordinates),
                    table=d.v.table, cap=CAP, tsize=table_size(len(d.L)),
                    nq=len(m.coordinates), nl=len(d.L), nu=len(m.inputs),
                    ny=sum(len(n) for _, n in self.sig["y"]), PREFIX=c_prefix(self.plant))

    def own(self):
        """(element name, offset in x) of the controller's own states."""
        return [(n, off) for _, n, off in self.own_state()]

    def controller_h(self, real="double"):
        d, m = self.d, self.d.m
        state = [(n, f"{b} (x[{off}] of the runtime's state)") for b, n, off in self.own_state()]
        state += [(n, "memory of the two-point differences" if n != "started" else
                   "0 before the first step, then 1") for n in self.memory()]
        state += [(f"{n}_rate", f"the last step's rate of {n} (update 1)") for n, _ in self.own()]
        state += [("rates", "1 once the rates above are set (update 1)")]
        return render("deploy/controller.h", **self.common(), real=real, nominal_theta=self.nominal_theta(),
                      npp=sum(len(n) for _, n in self.pprog.signature["pp"]),
                      algorithm=d.v.algorithm, kind="adaptive" if d.v.adaptive else "non-adaptive",
                      coords=m.coordinates, links=d.L, inputs=list(m.inputs),
                      own_layout=[(b, n) for b, n, _ in self._blocks("x") if b not in ("q", "qd")],
                      param_fields=[(f, _doc(b, n)) for b, n, f in self.param_rows()],
                      state_fields=state, y_names=[n for _, names in self.sig["y"] for n in names])

    def nominal_theta(self) -> list[str]:
        """The full theta at the nominal plant pp[] (the exact algorithm's model-based
        measurements at an observed state), as C expressions; [] without them."""
        if not (self.observer and self.exact):
            return []
        k, out = 0, []
        for b, names, _ in self._blocks("theta", self.sig_full):
            for i, n in enumerate(names):
                if b in PLANT_BLOCKS:
                    out.append(f"pp[{k}]")
                    k += 1
                else:
                    out.append(f"ref[{i}]" if b == "ref" else f"p->{field(b, n)}")
        return out

    def controller_c(self, dctrl, real="double", sense=None):
        d, m = self.d, self.d.m
        rows = self.param_rows()
        theta_rows = [r for r in rows if r[0] not in ("p_hat0", "update")]
        theta_exprs = [f"ref[{i}]" if b == "ref" else f"p->{field(b, n)}"
                       for b, names, _ in self._blocks("theta") for i, n in enumerate(names)]
        falling = [f"{factorial(k)}.0" + ("f" if real == "float" else "") for k in range(5)]
        shift = _taylor_shift_c(len(d.L), real) if d.v.table else []
        y_off = {b: off for b, _, off in self._blocks("y")}
        return render("deploy/controller.c", **self.common(), casadi_header=f"{self.P}_ctrl_casadi.h",
                      real=real, zero="0.0f" if real == "float" else "0.0",
                      one="1.0f" if real == "float" else "1.0", f="(float)" if real == "float" else "",
                      nx=sum(len(n) for _, n in self.sig["x"]), nz=len(self.memory()),
                      nth=len(theta_exprs), nmeas=2 * len(d.L) if self.exact else 0, nxc=len(self.own()),
                      theta_fields=theta_exprs, falling=falling, shift=shift, own=self.own(),
                      own_blocks=self.own_state(), memory=self.memory(), coords=m.coordinates,
                      param_rows=[(b, f) for b, _, f in theta_rows],
                      boxes=[n for b, n, _ in rows if b == "p_min"],
                      p_hat0=[n for b, n, _ in rows if b == "p_hat0"],
                      integrate_mr=d.integrate_mr, motors=d.M, q_mr_alg_offset=y_off.get("q_mr_alg", 0),
                      sz_arg=max(dctrl.sz_arg(), 6), sz_res=max(dctrl.sz_res(), 4),
                      sz_iw=max(dctrl.sz_iw(), 1), sz_w=max(dctrl.sz_w(), 1),
                      nominal_theta=self.nominal_theta(), **self._law_checks(real),
                      **(_sizes("s_", sense) if sense is not None else {}))

    def _law_checks(self, real) -> dict:
        """The prediction laws' start (own_start: filters 0, P = diag(Gamma)) and checks
        (bandwidth: lambda_f h <= pi; gamma_squares: |diag(Gamma)|_F^2 below k_0^2)."""
        d, zero = self.d, "0.0f" if real == "float" else "0.0"
        gamma = [f"p->{field('Gamma', s.name)}" for s in d.p]
        start = {s.name: zero for s in sum(d.Wf, []) + d.tauw + sum(d.frh, [])}   # friction estimates from 0
        start.update({s.name: (gamma[i] if i == j else zero) for (i, j), s in zip(d.P_pairs, d.Pu)})
        return dict(own_start=start, bandwidth=f"p->{field('lambda_f', 'lambda_f')}" if d.Wf else "",
                    k_0=f"p->{field('k_0', 'k_0')}", gamma_squares=" + ".join(f"{g} * {g}" for g in gamma) if d.Pu else "")

    def plant_sources(self, plant_dyn, sense=None):
        c = self.common()
        pp_rows = [(b, n) for b, names, _ in self._blocks("pp", self.pprog.signature) for n in names]
        sense_theta = [f"ref[{i}]" if b == "ref" else f"{'pp' if b in PLANT_BLOCKS else 'p'}->{field(b, n)}"
                       for b, names, _ in self._blocks("theta", self.sig_full) for i, n in enumerate(names)]
        sizes = {} if sense is None else dict(
            s_sz_arg=max(sense.sz_arg(), 5), s_sz_res=max(sense.sz_res(), 1),
            s_sz_iw=max(sense.sz_iw(), 1), s_sz_w=max(sense.sz_w(), 1))
        h = render("deploy/plant.h", **c, plant_fields=[(field(b, n), _doc(b, n)) for b, n in pp_rows])
        cc = render("deploy/plant.c", **c, casadi_header=f"{self.P}_plant_casadi.h",
                    pp_fields=[field(b, n) for b, n in pp_rows], npp=len(pp_rows),
                    sense_theta=sense_theta, own=self.own(), nx=sum(len(n) for _, n in self.sig["x"]),
                    p_sz_arg=max(plant_dyn.sz_arg(), 5), p_sz_res=max(plant_dyn.sz_res(), 1),
                    p_sz_iw=max(plant_dyn.sz_iw(), 1), p_sz_w=max(plant_dyn.sz_w(), 1), **sizes)
        return h, cc

    def loop_c(self):
        from codegen.emit.csource import LOOP_ARGS
        pp_fields = [field(b, n) for b, names, _ in self._blocks("pp", self.pprog.signature) for n in names]
        full = self._blocks("theta", external(self.sig_full, len(self.d.L)))
        from_theta = [("pp" if b in PLANT_BLOCKS else "p", field(b, n), off + i)
                      for b, names, off in full if b != "table" for i, n in enumerate(names)]
        assert [f for t, f, _ in from_theta if t == "pp"] == pp_fields     # the plant's order
        table_at = [off for b, _, off in full if b == "table"]
        return render("deploy/loop.c", **self.common(), args=LOOP_ARGS, from_theta=from_theta,
                      table_at=table_at[0] if table_at else None,
                      p_hat0=[s.name for s in self.d.p] if self.d.v.adaptive else [],
                      own=self.own(), memory=self.memory(), nx=sum(len(n) for _, n in self.sig["x"]),
                      nm=self.n_measured(), npp=len(pp_fields),
                      pp_theta=[i for t, _, i in from_theta if t == "pp"])

    def n_sensors(self) -> int:
        """Rows of the sensors' y (0 without an observer)."""
        return sum(len(n) for _, n in self.sensor_groups) if self.observer else 0

    def n_measured(self) -> int:
        """Length of the measured signals m = [q, qd (, qdd_l, q3_l)] the sensors degrade."""
        return 2 * len(self.d.m.coordinates) + (2 * len(self.d.L) if self.exact else 0)

    def write(self, folder: Path) -> list[str]:
        """Write the variant's deployable sources (and its loop) into ``folder``, and the
        controller in single precision into ``folder/single`` (its CasADi code generated with
        ``casadi_real`` float and without <math.h>, its sin, sqrt, ... standing for sinf,
        sqrtf, ...: :data:`FLOAT_MATH`; the plant stays in double). Returns the .c files the
        library compiles (the double ones)."""
        folder.mkdir(parents=True, exist_ok=True)
        ctrl_funcs, plant_funcs = self.functions()
        for name, funcs in ((f"{self.P}_ctrl_casadi", ctrl_funcs), (f"{self.P}_plant_casadi", plant_funcs)):
            _casadi_file(folder, name, funcs, render("deploy/casadi_pragma.c"))
        (folder / "controller.h").write_text(self.controller_h())
        sense = ctrl_funcs[1] if len(ctrl_funcs) > 1 else None
        (folder / "controller.c").write_text(self.controller_c(ctrl_funcs[0], sense=sense))
        single = folder / "single"
        single.mkdir()
        _casadi_file(single, f"{self.P}_ctrl_casadi", ctrl_funcs, render("deploy/casadi_float.c", functions=FLOAT_MATH),
                     {"casadi_real": "float", "include_math": False})
        (single / "controller.h").write_text(self.controller_h("float"))
        (single / "controller.c").write_text(self.controller_c(ctrl_funcs[0], "float", sense))
        h, c = self.plant_sources(*plant_funcs)
        (folder / "plant.h").write_text(h)
        (folder / "plant.c").write_text(c)
        (folder / "deployed_loop.c").write_text(self.loop_c())
        return [f"{self.P}_ctrl_casadi.c", "controller.c", f"{self.P}_plant_casadi.c", "plant.c",
                "deployed_loop.c"]


def _sizes(tag: str, f) -> dict:
    """The work sizes of a CasADi function's call, for a template (at least 5 arguments, 3 results)."""
    return {f"{tag}sz_arg": max(f.sz_arg(), 5), f"{tag}sz_res": max(f.sz_res(), 3),
            f"{tag}sz_iw": max(f.sz_iw(), 1), f"{tag}sz_w": max(f.sz_w(), 1)}


def _taylor_shift_c(J: int, real: str) -> list[str]:
    """The C statements of the reference evaluator's Taylor shift (codegen.derive.reference)
    for ``J`` joints, unrolled (d from the coefficients c, tau, inside; into ref): measured 4x
    faster than the loops at -O2 for the Panda's 7 joints."""
    lines = [" ".join(f"d[{m}][{j}] = c[{m * J + j}];" for j in range(J)) for m in range(DEGREE_1)]
    suffix = "f" if real == "float" else ""
    for k in range(ORDERS):
        for m in range(DEGREE_1 - 2, k - 1, -1):
            lines.append(" ".join(f"d[{m}][{j}] = d[{m}][{j}] + tau * d[{m + 1}][{j}];" for j in range(J)))
        for j in range(J):
            v = f"d[{k}][{j}]" if k < 2 else f"d[{k}][{j}] * factorial[{k}]"
            lines.append(f"ref[{k * J + j}] = {v};" if k == 0 else f"ref[{k * J + j}] = inside ? {v} : 0.0{suffix};")
    return lines


def _casadi_file(folder: Path, name: str, funcs, head: str, opts=None):
    """CasADi's C of ``funcs`` as ``folder/name.c`` (and its header), ``head`` (rendered from
    a template) before it."""
    cg = ca.CodeGenerator(f"{name}.c", {"with_header": True, **(opts or {})})
    for f in funcs:
        cg.add(f)
    cg.generate(str(folder) + os.sep)
    src = folder / f"{name}.c"      # CasADi leaves work arguments unused (-Wextra): a pragma
    src.write_text(head + src.read_text())
