"""Expressions of plant files, parsed by a grammar of our own: never evaluated as Python.

Text is parsed with :mod:`ast` and turned into SymPy objects from a whitelist of
node types only: numbers, ``+ - * / **``, unary minus and plus, declared names,
the constant ``pi`` and calls of a fixed set of functions with positional
arguments. Attribute access, subscripts, keywords, strings, lambdas,
comprehensions and everything else are refused with a :class:`ModelError`.
Literal sizes and numeric powers are bounded before SymPy computes anything,
so a short text cannot hang or exhaust memory.
"""
from __future__ import annotations

import ast
import keyword
import math
import re

import sympy as sp

from codegen.errors import ModelError

# every function is smooth where it is defined: the derivation differentiates the desired path
# up to its snap and the model's terms twice more along it, through every mode and the export
FUNCTIONS = {n: getattr(sp, n) for n in (
    "sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sqrt", "exp", "log",
    "sinh", "cosh", "tanh")}
ARITY = {"atan2": (2, 2)}
# refused when the file is read, saying why (their derivatives are steps and impulses)
NON_SMOOTH = {"Abs": "sqrt(x**2 + eps**2)", "Min": "(a + b - sqrt((a - b)**2 + eps**2))/2",
              "Max": "(a + b + sqrt((a - b)**2 + eps**2))/2", "sign": "tanh(x/eps)",
              "floor": "a smooth function", "ceiling": "a smooth function", "Heaviside": "(1 + tanh(x/eps))/2"}
CONSTANTS = {"pi": sp.pi}
ALLOWED = (f"only numbers, + - * / **, declared names, pi and calls of {', '.join(sorted(FUNCTIONS))} "
           "may appear")

MAX_TEXT = 4000          # characters of one expression
MAX_DEPTH = 60           # nesting of the expression tree
MAX_DIGITS = 30          # digits of an integer literal
MAX_NUMBER_LOG10 = 300   # |numeric constants| within 1e-300 .. 1e300 (or 0)
MAX_RATIONAL_DIGITS = 60  # digits of a folded rational's numerator and denominator

NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*\Z")


# names become C identifiers of the exported controller (struct fields): C's keywords are refused
C_KEYWORDS = frozenset("""auto break case char const continue default do double else enum extern
float for goto if inline int long register restrict return short signed sizeof static struct
switch typedef union unsigned void volatile while""".split())


def name_problem(name: str) -> str:
    """Why ``name`` cannot be declared in a plant file ('' if it can).

    The grammar builds its own symbols and never looks a name up in SymPy, so SymPy's own
    names (``I``, ``E``, ``N``, ``beta``, ...) are ordinary names here."""
    if not isinstance(name, str) or not NAME.match(name):
        return "is not a name (letters, digits and _, starting with a letter)"
    if "__" in name:
        return "contains '__', which the generator uses for its own names"
    if keyword.iskeyword(name) or keyword.issoftkeyword(name):
        return "is a Python keyword"
    if name == "t":
        return "is the time"
    if name in FUNCTIONS or name in CONSTANTS:
        return "is a function or constant of the expression language"
    if name in C_KEYWORDS:
        return "is a C keyword (names become identifiers of the generated C)"
    return ""


class _Builder:
    def __init__(self, text: str, symbols: dict, where: str):
        self.text, self.symbols, self.where = text, symbols, where

    def fail(self, why: str):
        raise ModelError(f"{self.where} = {self.text!r}: {why}")

    def build(self, node, depth=0):
        if depth > MAX_DEPTH:
            self.fail(f"is nested more than {MAX_DEPTH} levels deep")
        if isinstance(node, ast.Expression):
            return self.build(node.body, depth + 1)
        if isinstance(node, ast.Constant):
            return self.number(node)
        if isinstance(node, ast.Name):
            if node.id in self.symbols:
                return self.symbols[node.id]
            if node.id in CONSTANTS:
                return CONSTANTS[node.id]
            if node.id in FUNCTIONS:
                self.fail(f"'{node.id}' is a function: call it, as in {node.id}(x)")
            self.fail(f"uses undeclared symbol(s) ['{node.id}']; declare them in 'coordinates' or "
                      "'parameters'")
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            v = self.build(node.operand, depth + 1)
            return -v if isinstance(node.op, ast.USub) else v
        if isinstance(node, ast.BinOp) and isinstance(node.op, (ast.Add, ast.Sub, ast.Mult,
                                                                ast.Div, ast.Pow)):
            a, b = self.build(node.left, depth + 1), self.build(node.right, depth + 1)
            if isinstance(node.op, ast.Pow):
                return self.power(a, b)
            if isinstance(node.op, ast.Div) and b == 0:
                self.fail("divides by zero")
            r = {ast.Add: lambda: a + b, ast.Sub: lambda: a - b, ast.Mult: lambda: a * b,
                 ast.Div: lambda: a / b}[type(node.op)]()
            return self.bounded(r)
        if isinstance(node, ast.Call):
            if isinstance(node.func, ast.Attribute):
                self.fail(f"attribute access may not appear; {ALLOWED}")
            if isinstance(node.func, ast.Name) and node.func.id in NON_SMOOTH:
                self.fail(f"{node.func.id} is not smooth: the controllers differentiate the desired path "
                          f"up to its fourth derivative and the model twice more, and {node.func.id}'s "
                          f"derivatives jump at its kink; write a smooth form such as "
                          f"{NON_SMOOTH[node.func.id]} with a small eps")
            if not isinstance(node.func, ast.Name) or node.func.id not in FUNCTIONS:
                what = f"'{node.func.id}'" if isinstance(node.func, ast.Name) else "a non-name"
                self.fail(f"calls {what}; {ALLOWED}")
            if node.keywords:
                self.fail("function calls take no keyword arguments")
            lo, hi = ARITY.get(node.func.id, (1, 1))
            if not lo <= len(node.args) <= hi or any(isinstance(a, ast.Starred) for a in node.args):
                self.fail(f"{node.func.id} takes {lo if lo == hi else f'{lo} to {hi}'} argument(s)")
            return FUNCTIONS[node.func.id](*[self.build(a, depth + 1) for a in node.args])
        kind = type(node).__name__
        hint = {"Attribute": "attribute access", "Subscript": "subscripts", "Lambda": "lambdas",
                "Compare": "comparisons", "BoolOp": "and/or", "IfExp": "conditional expressions",
                "ListComp": "comprehensions", "GeneratorExp": "comprehensions", "Tuple": "tuples",
                "List": "lists", "Dict": "dicts", "Set": "sets", "JoinedStr": "strings",
                "NamedExpr": "assignments", "Starred": "unpacking"}.get(kind, kind)
        self.fail(f"{hint} may not appear; {ALLOWED}")

    def number(self, node):
        v = node.value
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.fail(f"only numbers and names may appear, not {type(v).__name__} {v!r}")
        if isinstance(v, int):
            if len(str(abs(v))) > MAX_DIGITS:
                self.fail(f"an integer literal has more than {MAX_DIGITS} digits")
            return sp.Integer(v)
        if not math.isfinite(v):
            self.fail("a number literal is not finite")
        seg = ast.get_source_segment(self.text, node) or repr(v)
        return self.bounded(sp.Rational(seg.replace("_", "")))      # exact, as written

    def bounded(self, r):
        if r.is_Number:
            if r.is_Rational:
                if max(len(str(abs(r.p))), len(str(r.q))) > MAX_RATIONAL_DIGITS:
                    self.fail(f"a constant needs more than {MAX_RATIONAL_DIGITS} digits")
            if r != 0 and not (-MAX_NUMBER_LOG10 <= math.log10(abs(float(r))) <= MAX_NUMBER_LOG10):
                self.fail(f"a constant is outside 1e-{MAX_NUMBER_LOG10} .. 1e{MAX_NUMBER_LOG10}")
        return r

    def power(self, a, b):
        if b.is_Number:
            if not b.is_Rational or abs(b) > 64:
                self.fail("an exponent must be a rational number of size at most 64 (or an "
                          "expression of the parameters)")
            if a.is_Number:
                if a == 0 and b < 0:
                    self.fail("divides by zero")
                if a != 0 and abs(float(b) * math.log10(abs(float(a)))) > MAX_NUMBER_LOG10:
                    self.fail(f"a power is outside 1e-{MAX_NUMBER_LOG10} .. 1e{MAX_NUMBER_LOG10}")
        return self.bounded(a ** b)


def parse_expression(value, symbols: dict, where: str) -> sp.Expr:
    """SymPy expression of a plant-file value (a string or a finite number), by our own grammar.

    ``symbols``: the names allowed here -> their SymPy symbols (or expressions).
    """
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise ModelError(f"{where} must be an expression string or a number, got {value!r}")
    if not isinstance(value, str):
        if isinstance(value, float) and not math.isfinite(value):
            raise ModelError(f"{where} = {value!r} is not finite")
        value = repr(value)
    if len(value) > MAX_TEXT:
        raise ModelError(f"{where}: the expression is longer than {MAX_TEXT} characters")
    try:
        tree = ast.parse(value.strip(), mode="eval")
    except (SyntaxError, ValueError, RecursionError, MemoryError) as exc:
        msg = exc.msg if isinstance(exc, SyntaxError) else type(exc).__name__
        raise ModelError(f"{where} = {value!r}: cannot parse ({msg})") from None
    b = _Builder(value.strip(), symbols, where)
    try:
        e = b.build(tree)
    except RecursionError:
        raise ModelError(f"{where} = {value!r}: is nested too deeply") from None
    if not isinstance(e, sp.Expr) or e.has(sp.zoo, sp.oo, -sp.oo, sp.nan, sp.I):
        raise ModelError(f"{where} = {value!r} is not a finite real expression")
    return e
