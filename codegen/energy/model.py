"""Plant descriptions: parse the ``[model]`` table of a plant config into SymPy objects.

A plant is written once, symbolically: generalized coordinates, named
parameters, planar bodies (mass at a position, rotational inertia about an
absolute angle) or explicit kinetic/potential energies, elastic transmissions
(link coordinate, motor coordinate, stiffness symbol), inputs (each a
generalized force on one coordinate), an optional lumped parameterization and
the desired link trajectory as expressions of time ``t``.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import sympy as sp

from codegen.errors import ModelError
from codegen.energy.expr import name_problem, parse_expression

def vel_name(c: str, order: int = 1) -> str:
    """Name of the ``order``-th time derivative symbol of coordinate ``c``."""
    return c if order == 0 else f"{c}_{'d' * order}ot"


@dataclass
class Transmission:
    """An elastic joint: its link and motor coordinates and the spring's stiffness expression."""
    link: str
    motor: str
    stiffness: sp.Expr


@dataclass
class PlantModel:
    """A parsed plant description (all SymPy, nothing derived yet)."""
    name: str
    coordinates: list[str]
    parameters: list[str]
    known: list[str]
    unknown: list[str]
    inputs: dict[str, str]                  # input name -> coordinate it drives
    kinetic: sp.Expr
    potential: sp.Expr                      # gravity and other non-spring potential
    transmissions: list[Transmission]
    lumped: dict[str, sp.Expr]              # lumped parameter name -> expression
    traj_parameters: list[str]
    desired: dict[str, sp.Expr]             # link coordinate -> q_ld(t)
    syms: dict[str, sp.Symbol] = field(repr=False, default_factory=dict)
    units: dict[str, str] = field(default_factory=dict)   # coordinate/input/parameter -> unit label

    @property
    def q(self):
        return sp.Matrix([self.syms[c] for c in self.coordinates])

    def deriv(self, order: int):
        """Column of the ``order``-th time derivatives of q (symbols)."""
        return sp.Matrix([self.syms[vel_name(c, order)] for c in self.coordinates])

    @property
    def motors(self):
        return [tr.motor for tr in self.transmissions]

    @property
    def elastic_links(self):
        return [tr.link for tr in self.transmissions]

    @property
    def links(self):
        return [c for c in self.coordinates if c not in self.motors]

    @property
    def stiff_links(self):
        return [c for c in self.links if c not in self.elastic_links]

    @property
    def elastic(self) -> bool:
        return bool(self.transmissions)

    def index(self, names):
        return [self.coordinates.index(c) for c in names]

    def param_symbols(self, names=None):
        return [self.syms[p] for p in (self.parameters if names is None else names)]


# suffixes and prefixes of the names the generator derives from declared ones
_DERIVED_SUFFIXES = ("_dot", "_ddot", "_dddot", "_r", "_r_dot", "_r_ddot", "_r_dddot", "_r_ddddot",
                     "_hat", "_hat_dot", "_prev", "_applied", "_acc", "_jerk_rhs", "_alg",
                     "_r_alg", "_dot_prev", "_r_dot_prev", "_applied_dot")
_DERIVED_PREFIXES = ("Lambda_", "kappa_", "Gamma_", "umax_", "H_ll_")
_GENERATED = {"h", "started", "params", "theta", "traj", "x", "z", "u", "q", "qd", "y"}


def _names(table, key, where, required=True):
    v = table.get(key, [] if not required else None)
    if v is None:
        raise ModelError(f"{where}: missing key '{key}'")
    if not isinstance(v, list) or not all(isinstance(s, str) for s in v):
        raise ModelError(f"{where}: '{key}' must be a list of names, got {v!r}")
    if len(set(v)) != len(v):
        raise ModelError(f"{where}: '{key}' names a symbol twice: {v!r}")
    return v


def _check_declared(declared: dict, coords, where):
    """Refuse declared names that are not names, or that collide with each other, the time, a
    coordinate's derived names, the generated names, Python keywords or SymPy's names."""
    owner = {}
    for kind, names in declared.items():
        for n in names:
            why = name_problem(n)
            if why and not (kind == "input" and n in _GENERATED):
                raise ModelError(f"{where}: {kind} name '{n}' {why}")
            if n in owner:
                raise ModelError(f"{where}: '{n}' is declared both as {owner[n]} and as {kind}")
            owner[n] = kind
    derived = {}
    for c in coords:
        for k in range(1, 6):
            derived[vel_name(c, k)] = f"the {k}. time derivative of coordinate '{c}'"
        for suf in ("_r", "_r_dot", "_r_ddot", "_r_dddot", "_r_ddddot", "_des", "_des_dot"):
            derived[c + suf] = f"a reference the generator derives from coordinate '{c}'"
        for k in range(5):
            derived[f"{c}_des_{k}"] = f"the desired path of coordinate '{c}'"
    for n, kind in owner.items():
        if n in derived:
            raise ModelError(f"{where}: {kind} name '{n}' collides with {derived[n]}")
        if kind != "coordinate":
            hit = next((s for s in _DERIVED_SUFFIXES if n.endswith(s)), None) or \
                next((p for p in _DERIVED_PREFIXES if n.startswith(p)), None)
            if hit:
                raise ModelError(f"{where}: {kind} name '{n}' has the form of a generated name "
                                 f"('{hit}'); choose another")
            if n in _GENERATED and kind != "input":
                raise ModelError(f"{where}: {kind} name '{n}' is a name the generator uses")


def parse_model(name: str, table: dict, where: str = "") -> PlantModel:
    """Turn the ``[model]`` table of a plant config into a :class:`PlantModel`."""
    where = where or f"plant '{name}'"
    coords = _names(table, "coordinates", where)
    params = _names(table, "parameters", where)
    traj = table.get("trajectory", {})
    tpars = _names(traj, "parameters", f"{where} [model.trajectory]", required=False)
    inputs = _inputs(table, coords, where)
    defines = list(traj.get("define", {}))
    _check_declared({"coordinate": coords, "parameter": params, "trajectory parameter": tpars,
                     "lumped parameter": list(table.get("lumped", {})), "input": list(inputs),
                     "trajectory helper": defines}, coords, where)
    syms = {"t": sp.Symbol("t", real=True)}
    for c in coords:
        for k in range(4):
            syms[vel_name(c, k)] = sp.Symbol(vel_name(c, k), real=True)
    for p in params + tpars:
        syms[p] = sp.Symbol(p, real=True)

    def expr(text, what, allowed):
        return parse_expression(text, {n: syms[n] for n in allowed}, f"{where}: {what}")

    known = _names(table, "known", where, required=False)
    unknown = _names(table, "unknown", where, required=False)
    for lst, key in ((known, "known"), (unknown, "unknown")):
        bad = [p for p in lst if p not in params]
        if bad:
            raise ModelError(f"{where}: '{key}' names {bad}, which are not parameters")
    kinetic, potential, angles = _energies(table, coords, params, syms, expr, where)
    trans = _transmissions(table, coords, params, expr, where)
    lumped = {k: expr(v, f"lumped {k}", params) for k, v in table.get("lumped", {}).items()}
    for k in lumped:
        syms[k] = sp.Symbol(k, real=True)
    desired = _desired(traj, coords, params, tpars, syms, expr, where)
    m = PlantModel(name, coords, params, known, unknown, dict(inputs), kinetic, potential,
                   trans, lumped, tpars, desired, syms)
    m.units = _units(m, table, angles)
    undriven = [c for c in m.links if c not in m.elastic_links and c not in inputs.values()]
    if undriven:
        raise ModelError(f"{where}: coordinate(s) {undriven} neither driven nor elastically driven: "
                         "no input drives them and no transmission ends on them")
    missing = [c for c in m.links if c not in desired]
    if missing:
        if not traj.get("desired"):
            raise ModelError(f"{where}: no desired trajectory: add [model.trajectory] with "
                             f"'desired' link positions for {missing}")
        raise ModelError(f"{where}: no desired trajectory for link coordinate(s) {missing}")
    return m


def _units(m: PlantModel, table: dict, angles: set) -> dict:
    """Unit labels: declared in ``[model] units``, else inferred. A coordinate is an angle [rad]
    if it is a body's angle or appears inside sin, cos or tan of the energies, else a length [m];
    a motor has its link's unit; an input N or Nm by the coordinate it drives; a body's mass kg,
    a stiffness N/m or Nm/rad; other parameters only as declared."""
    trig = m.kinetic.atoms(sp.sin, sp.cos, sp.tan) | m.potential.atoms(sp.sin, sp.cos, sp.tan)
    inside = {s.name for f in trig for s in f.free_symbols}
    unit = {c: "rad" if c in angles or c in inside else "m" for c in m.coordinates}
    for tr in m.transmissions:
        unit[tr.motor] = unit[tr.link]
        if tr.stiffness.is_Symbol:
            unit[tr.stiffness.name] = "Nm/rad" if unit[tr.link] == "rad" else "N/m"
    for b in table.get("bodies", []):
        if isinstance(b.get("mass"), str) and b["mass"] in m.parameters:
            unit[b["mass"]] = "kg"
    declared = dict(table.get("units", {}))
    unit.update({c: declared[c] for c in m.coordinates if c in declared})
    for u, c in m.inputs.items():
        unit[u] = {"rad": "Nm", "m": "N"}.get(unit[c], "")
    unit.update(declared)
    return unit


def _inputs(table, coords, where) -> dict:
    inputs = table.get("inputs")
    if not isinstance(inputs, dict) or not inputs:
        raise ModelError(f"{where}: 'inputs' must be a table input name -> driven coordinate")
    for u, c in inputs.items():
        if c not in coords:
            raise ModelError(f"{where}: input '{u}' drives '{c}', which is not a coordinate "
                             f"(coordinates: {coords})")
    if len(set(inputs.values())) != len(inputs):
        raise ModelError(f"{where}: two inputs drive the same coordinate")
    if len(inputs) > len(coords):
        raise ModelError(f"{where}: {len(inputs)} inputs for {len(coords)} coordinates")
    return inputs


def _energies(table, coords, params, syms, expr, where):
    """(kinetic, potential) energy from the explicit energies and the bodies."""
    geo = coords + params
    vel = [vel_name(c) for c in coords]
    qd = [syms[v] for v in vel]
    kinetic = expr(table.get("kinetic", 0), "kinetic", geo + vel)
    potential = expr(table.get("potential", 0), "potential", geo)
    gravity = table.get("gravity", [0, 0])
    if not isinstance(gravity, list) or len(gravity) != 2:
        raise ModelError(f"{where}: 'gravity' must be a planar vector [g_x, g_y]")
    grav = [expr(g, "gravity", params) for g in gravity]
    angles = set()
    for i, body in enumerate(table.get("bodies", [])):
        bw = f"body {body.get('name', i)}"
        if "mass" in body:
            m = expr(body["mass"], f"{bw} mass", params)
            pos = body.get("position")
            if not isinstance(pos, list) or len(pos) != 2:
                raise ModelError(f"{where}: {bw} needs a planar 'position' [x, y]")
            p = sp.Matrix([expr(s, f"{bw} position", geo) for s in pos])
            pdot = p.jacobian(sp.Matrix([syms[c] for c in coords])) * sp.Matrix(qd)
            kinetic += m * (pdot.T * pdot)[0] / 2
            potential -= m * (grav[0] * p[0] + grav[1] * p[1])
        if "inertia" in body:
            inertia = expr(body["inertia"], f"{bw} inertia", params)
            if "angle" not in body:
                raise ModelError(f"{where}: {bw} has an inertia but no 'angle'")
            ang = expr(body["angle"], f"{bw} angle", geo)
            angles |= {s.name for s in ang.free_symbols} & set(coords)
            angd = sum(sp.diff(ang, syms[c]) * syms[vel_name(c)] for c in coords)
            kinetic += inertia * angd ** 2 / 2
        if "mass" not in body and "inertia" not in body:
            raise ModelError(f"{where}: {bw} has neither 'mass' nor 'inertia'")
    return kinetic, potential, angles


def _transmissions(table, coords, params, expr, where):
    trans = []
    for tr in table.get("transmissions", []):
        for key in ("link", "motor", "stiffness"):
            if key not in tr:
                raise ModelError(f"{where}: transmission {tr!r} lacks '{key}'")
        for key in ("link", "motor"):
            if tr[key] not in coords:
                raise ModelError(f"{where}: transmission names {key} '{tr[key]}', which is not "
                                 f"a coordinate (coordinates: {coords})")
        trans.append(Transmission(tr["link"], tr["motor"],
                                  expr(tr["stiffness"], "stiffness", params)))
    return trans


def _desired(traj, coords, params, tpars, syms, expr, where):
    """Link coordinate -> desired position q_ld(t), helpers of ``define`` substituted."""
    local_names = ["t"] + params + tpars
    defined = {}
    for k, v in dict(traj.get("define", {})).items():
        e = expr(v, f"trajectory {k}", local_names + list(defined))
        defined[k] = e.subs(defined)
        syms.setdefault(k, sp.Symbol(k, real=True))
    desired = {}
    for c, v in traj.get("desired", {}).items():
        if c not in coords:
            raise ModelError(f"{where}: desired trajectory for '{c}', which is not a coordinate")
        e = expr(v, f"desired {c}", local_names + list(defined))
        desired[c] = e.subs({syms[k]: val for k, val in defined.items()})
    return desired
