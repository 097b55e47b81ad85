"""Plant descriptions: parse the ``[model]`` table of a plant config into SymPy objects.

A plant is written once, symbolically: generalized coordinates, named
parameters, planar bodies (mass at a position, rotational inertia about an
absolute angle) or explicit kinetic/potential energies, elastic transmissions
(link coordinate, motor coordinate, stiffness symbol), inputs (each a
generalized force on one coordinate), an optional lumped parameterization and
the desired link trajectory as expressions of time ``t``.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field

import sympy as sp

from .errors import ModelError

_ALLOWED_FUNCS = {n: getattr(sp, n) for n in (
    "sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sqrt", "exp", "log",
    "sinh", "cosh", "tanh", "pi", "Rational")}


_NUMBER = re.compile(r"(?<![A-Za-z_])\d+\.?\d*(?:[eE][+-]?\d+)?")
_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_CHARS = re.compile(r"^[A-Za-z0-9_+\-*/(). ,]*$")


def _check_tokens(text: str, allowed: set, where: str):
    """Refuse anything but numbers, operators and declared names before SymPy evaluates it."""
    if not _CHARS.match(text) or "__" in text:
        raise ModelError(f"{where}: only numbers, + - * / ** ( ) and declared names may appear")
    for name in _IDENT.findall(_NUMBER.sub("0", text)):
        if name not in allowed and name not in _ALLOWED_FUNCS:
            raise ModelError(f"{where}: uses undeclared symbol(s) ['{name}']; declare them in "
                             "'coordinates' or 'parameters'")


def vel_name(c: str, order: int = 1) -> str:
    """Name of the ``order``-th time derivative symbol of coordinate ``c``."""
    return c if order == 0 else f"{c}_{'d' * order}ot"


@dataclass
class Transmission:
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


def _names(table, key, where, required=True):
    v = table.get(key, [] if not required else None)
    if v is None:
        raise ModelError(f"{where}: missing key '{key}'")
    if not isinstance(v, list) or not all(isinstance(s, str) and s.isidentifier() for s in v):
        raise ModelError(f"{where}: '{key}' must be a list of identifiers, got {v!r}")
    if len(set(v)) != len(v):
        raise ModelError(f"{where}: '{key}' names a symbol twice: {v!r}")
    return v


def parse_model(name: str, table: dict, where: str = "") -> PlantModel:
    """Turn the ``[model]`` table of a plant config into a :class:`PlantModel`."""
    where = where or f"plant '{name}'"
    coords = _names(table, "coordinates", where)
    params = _names(table, "parameters", where)
    tpars = _names(table.get("trajectory", {}), "parameters", f"{where} [model.trajectory]",
                   required=False)
    clash = set(coords) & set(params) | set(tpars) & (set(coords) | set(params))
    if clash:
        raise ModelError(f"{where}: symbol(s) {sorted(clash)} used both as coordinate and parameter")
    syms = {"t": sp.Symbol("t", real=True)}
    for c in coords:
        for k in range(4):
            syms[vel_name(c, k)] = sp.Symbol(vel_name(c, k), real=True)
    for p in params + tpars:
        syms[p] = sp.Symbol(p, real=True)

    def expr(text, what, allowed):
        if isinstance(text, (int, float)):
            return sp.nsimplify(text)
        if not isinstance(text, str):
            raise ModelError(f"{where}: {what} must be an expression string, got {text!r}")
        _check_tokens(text, set(allowed), f"{where}: {what} = {text!r}")
        local = {**_ALLOWED_FUNCS, **{n: syms[n] for n in allowed}}
        try:
            e = sp.sympify(text, locals=local, rational=True)
        except (sp.SympifyError, SyntaxError, TypeError, ValueError, AttributeError,
                ZeroDivisionError) as exc:
            raise ModelError(f"{where}: cannot parse {what} = {text!r}: {exc}") from None
        if not isinstance(e, sp.Expr):
            raise ModelError(f"{where}: {what} = {text!r} is not an expression")
        if e.has(sp.zoo, sp.oo, sp.nan, sp.I):
            raise ModelError(f"{where}: {what} = {text!r} is not a finite real expression")
        unknown = {s.name for s in e.free_symbols} - set(allowed)
        if unknown:
            raise ModelError(f"{where}: {what} = {text!r} uses undeclared symbol(s) "
                             f"{sorted(unknown)}; declare them in 'coordinates' or 'parameters'")
        return e

    geo = coords + params
    vel = [vel_name(c) for c in coords]
    known = _names(table, "known", where, required=False)
    unknown = _names(table, "unknown", where, required=False)
    for lst, key in ((known, "known"), (unknown, "unknown")):
        bad = [p for p in lst if p not in params]
        if bad:
            raise ModelError(f"{where}: '{key}' names {bad}, which are not parameters")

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

    qd = [syms[v] for v in vel]
    kinetic = expr(table.get("kinetic", 0), "kinetic", geo + vel)
    potential = expr(table.get("potential", 0), "potential", geo)
    grav = [expr(g, "gravity", params) for g in table.get("gravity", [0, 0])]
    if len(grav) != 2:
        raise ModelError(f"{where}: 'gravity' must be a planar vector [g_x, g_y]")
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
            angd = sum(sp.diff(ang, syms[c]) * syms[vel_name(c)] for c in coords)
            kinetic += inertia * angd ** 2 / 2
        if "mass" not in body and "inertia" not in body:
            raise ModelError(f"{where}: {bw} has neither 'mass' nor 'inertia'")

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
    lumped = {k: expr(v, f"lumped {k}", params) for k, v in table.get("lumped", {}).items()}
    for k in lumped:
        if k in syms:
            raise ModelError(f"{where}: lumped parameter '{k}' clashes with a declared symbol")
        syms[k] = sp.Symbol(k, real=True)

    traj = table.get("trajectory", {})
    defs = dict(traj.get("define", {}))
    local_names = ["t"] + params + tpars
    defined = {}
    for k, v in defs.items():
        e = expr(v, f"trajectory {k}", local_names + list(defined))
        defined[k] = e.subs(defined)
        syms.setdefault(k, sp.Symbol(k, real=True))
    desired = {}
    for c, v in traj.get("desired", {}).items():
        if c not in coords:
            raise ModelError(f"{where}: desired trajectory for '{c}', which is not a coordinate")
        e = expr(v, f"desired {c}", local_names + list(defined))
        desired[c] = e.subs({syms[k]: val for k, val in defined.items()})

    m = PlantModel(name, coords, params, known, unknown, dict(inputs), kinetic, potential,
                   trans, lumped, tpars, desired, syms)
    missing = [c for c in m.links if c not in desired]
    if missing:
        raise ModelError(f"{where}: no desired trajectory for link coordinate(s) {missing}")
    return m
