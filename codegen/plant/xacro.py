"""``.xacro`` robot files expanded by a grammar of this project's own (issue 45.9), not by ROS's
xacro, which evaluates ``${...}`` as Python: here a file is data, and every construct is read
by the rules below or refused in one line that names it and the file.

Read: ``xacro:property`` (a value, or a block of elements), ``xacro:arg`` with its default and
``$(arg name)``, ``$(find package)`` (through `codegen.plant.packages`), ``xacro:include``
(relative to the including file, ``$(find ...)/...`` or ``package://``), ``xacro:macro`` with
its parameters (``name``, ``name:=default``, ``name:=^`` / ``name:=^|default`` from the caller's
scope, ``*block`` and ``**blocks``) and its calls, ``xacro:insert_block``, ``xacro:if`` and
``xacro:unless``. An expression ``${...}`` is arithmetic on numbers, strings and properties:
``+ - * / // % **``, comparisons, ``and or not``, parentheses, ``pi`` and ``e``, and the
functions of `FUNCTIONS` (also as ``math.<name>``). Property dictionaries, YAML files, ``$(env
...)``, ``xacro:element`` and ``xacro:attribute`` are refused. As with ROS's xacro, file names in the
URDF (meshes) are left as written: a relative one is read relative to the top ``.xacro``.
"""
from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from pathlib import Path

from codegen.errors import ConfigError

NAMESPACES = ("http://www.ros.org/wiki/xacro", "http://ros.org/wiki/xacro")
FUNCTIONS = {"sin": math.sin, "cos": math.cos, "tan": math.tan, "asin": math.asin, "acos": math.acos,
             "atan": math.atan, "atan2": math.atan2, "sqrt": math.sqrt, "exp": math.exp, "log": math.log,
             "radians": math.radians, "degrees": math.degrees, "fabs": math.fabs, "abs": abs,
             "floor": math.floor, "ceil": math.ceil, "min": min, "max": max, "float": float, "int": int,
             "pow": math.pow}
CONSTANTS = {"pi": math.pi, "e": math.e, "True": True, "False": False, "true": True, "false": False}
MAX_DEPTH = 32            # includes and macro calls nested
MAX_ELEMENTS = 200_000    # elements the expansion writes


class _Scope:
    """Properties (name -> raw text, evaluated where used, as xacro does) and blocks, with a parent."""

    def __init__(self, parent=None):
        self.parent, self.values, self.blocks, self.macros = parent, {}, {}, {}

    def find(self, table: str, name: str):
        s = self
        while s is not None:
            if name in getattr(s, table):
                return getattr(s, table)[name]
            s = s.parent
        return None


# --- the expression grammar ----------------------------------------------------------------
_TOKEN = re.compile(r"\s*(?:(\d+\.\d*(?:[eE][-+]?\d+)?|\.\d+(?:[eE][-+]?\d+)?|\d+(?:[eE][-+]?\d+)?)|"
                    r"([A-Za-z_][A-Za-z_0-9]*(?:\.[A-Za-z_][A-Za-z_0-9]*)?)|('[^']*'|\"[^\"]*\")|"
                    r"(\*\*|//|==|!=|<=|>=|[-+*/%()<>,\[\]]))")


class _Expr:
    """A recursive-descent reader of one ``${...}`` body; ``value(name)`` gives a property."""

    def __init__(self, text: str, value, where: str):
        self.text, self.value, self.where = text, value, where
        self.toks, pos = [], 0
        text = text.rstrip()
        while pos < len(text):
            m = _TOKEN.match(text, pos)
            if not m or m.end() == pos:
                self.fail(f"cannot read {text[pos:pos + 12]!r}")
            kind = next(i for i in range(1, 5) if m.group(i) is not None)
            self.toks.append((kind, m.group(kind)))
            pos = m.end()
        self.i = 0

    def fail(self, why: str):
        raise ConfigError(f"{self.where}: ${{{self.text}}}: {why} (a .xacro is read by this project's own "
                          f"grammar: numbers, properties, arithmetic and {', '.join(sorted(FUNCTIONS))})")

    def peek(self):
        return self.toks[self.i] if self.i < len(self.toks) else (0, None)

    def take(self, sym=None):
        tok = self.peek()
        if sym is not None and tok[1] != sym:
            self.fail(f"expected {sym!r}" + (f", got {tok[1]!r}" if tok[1] else " at the end"))
        self.i += 1
        return tok

    def parse(self):
        v = self.disjunction()
        if self.i != len(self.toks):
            self.fail(f"unexpected {self.peek()[1]!r}")
        return v

    def _chain(self, word: str, operand, join):
        """operand (word operand)*, folded left by ``join``: ``or`` and ``and``."""
        v = operand()
        while self.peek() == (2, word):
            self.take()
            v = join(v, operand())
        return v

    def disjunction(self):
        return self._chain("or", self.conjunction, lambda a, b: a or b)

    def conjunction(self):
        return self._chain("and", self.negation, lambda a, b: a and b)

    def negation(self):
        if self.peek() == (2, "not"):
            self.take()
            return not self.negation()
        return self.comparison()

    def comparison(self):
        v = self.sum()
        ops = {"==": lambda a, b: a == b, "!=": lambda a, b: a != b, "<": lambda a, b: a < b,
               "<=": lambda a, b: a <= b, ">": lambda a, b: a > b, ">=": lambda a, b: a >= b}
        if self.peek()[1] in ops and self.peek()[0] == 4:
            op = self.take()[1]
            w = self.sum()
            v = self.apply(ops[op], v, w, op)
        return v

    def apply(self, f, a, b, op):
        try:
            return f(a, b)
        except (TypeError, ValueError, ZeroDivisionError, OverflowError) as e:
            self.fail(f"{a!r} {op} {b!r}: {e}")

    def sum(self):
        v = self.product()
        while self.peek()[0] == 4 and self.peek()[1] in ("+", "-"):
            op = self.take()[1]
            w = self.product()
            v = self.apply((lambda a, b: a + b) if op == "+" else (lambda a, b: a - b), v, w, op)
        return v

    def product(self):
        v = self.unary()
        ops = {"*": lambda a, b: a * b, "/": lambda a, b: a / b, "//": lambda a, b: a // b,
               "%": lambda a, b: a % b}
        while self.peek()[0] == 4 and self.peek()[1] in ops:
            op = self.take()[1]
            w = self.unary()
            v = self.apply(ops[op], v, w, op)
        return v

    def unary(self):
        if self.peek()[0] == 4 and self.peek()[1] in ("-", "+"):
            op = self.take()[1]
            v = self.unary()
            return self.apply(lambda a, b: -a if op == "-" else +a, v, None, op)
        return self.power()

    def power(self):
        v = self.atom()
        if self.peek() == (4, "**"):
            self.take()
            w = self.unary()
            v = self.apply(lambda a, b: a ** b, v, w, "**")
            if isinstance(v, complex) or (isinstance(v, (int, float)) and abs(v) > 1e300):
                self.fail("a power out of range")
        return v

    def atom(self):
        kind, tok = self.take()
        if kind == 1:
            return float(tok) if any(c in tok for c in ".eE") else int(tok)
        if kind == 3:
            return tok[1:-1]
        if kind == 4 and tok == "(":
            v = self.disjunction()
            self.take(")")
            return v
        if kind == 2:
            name = tok[5:] if tok.startswith("math.") else tok
            if "." in tok and not tok.startswith("math."):
                self.fail(f"{tok!r}: attributes (xacro.load_yaml, dictionaries) are not read")
            if self.peek() == (4, "("):
                if name not in FUNCTIONS:
                    self.fail(f"no function {tok!r}")
                self.take("(")
                args = []
                if self.peek() != (4, ")"):
                    args.append(self.disjunction())
                    while self.peek() == (4, ","):
                        self.take()
                        args.append(self.disjunction())
                self.take(")")
                try:
                    return FUNCTIONS[name](*args)
                except (TypeError, ValueError, OverflowError) as e:
                    self.fail(f"{tok}({', '.join(map(repr, args))}): {e}")
            if name in CONSTANTS and not tok.startswith("math.") or tok in ("math.pi", "math.e"):
                return CONSTANTS[name]
            if self.peek() == (4, "["):
                self.fail(f"{tok}[...]: property dictionaries are not read")
            return self.value(tok)
        self.fail(f"unexpected {tok!r}" if tok else "an empty expression")


def _number(text: str):
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def _text(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    return repr(v) if isinstance(v, float) else str(v)


def _params(text: str) -> list[str]:
    """A macro's ``params``, split at spaces outside quotes and ``${...}``."""
    out, cur, depth, quote = [], "", 0, None
    for i, ch in enumerate(text):
        if quote:
            quote = None if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        elif ch == "{" and text[i - 1:i] == "$":
            depth += 1
        elif ch == "}" and depth:
            depth -= 1
        elif ch.isspace() and not depth:
            if cur:
                out.append(cur)
            cur = ""
            continue
        cur += ch
    return out + ([cur] if cur else [])


class _Expander:
    def __init__(self, packages: dict, top: Path):
        self.packages, self.top, self.count = packages, top, 0
        self.args = {}

    # --- text: $(...) and ${...} -------------------------------------------------------
    def subst(self, text, scope: _Scope, where: str, depth: int = 0):
        """The value of an attribute or text: a lone ``${...}`` keeps its type; else a string
        (``depth``: properties evaluated inside properties)."""
        if text is None or ("${" not in text and "$(" not in text):
            return text
        text = re.sub(r"\$\((\w+)\s*([^)]*)\)", lambda m: self.dollar(m.group(1), m.group(2).strip(), where), text)
        parts = re.split(r"(\$\{[^}]*\})", text)
        if len(parts) == 3 and not parts[0] and not parts[2]:
            return self.evaluate(parts[1][2:-1], scope, where, depth)
        return "".join(_text(self.evaluate(p[2:-1], scope, where, depth)) if p.startswith("${") else p
                       for p in parts)

    def dollar(self, what: str, arg: str, where: str) -> str:
        if what == "arg":
            if arg not in self.args:
                raise ConfigError(f"{where}: $(arg {arg}): no xacro:arg {arg!r} with a default before it")
            return self.args[arg]
        if what == "find":
            from codegen.plant.packages import _ros_package_path
            d = self.packages.get(arg) or _ros_package_path(arg)
            if d is None:
                d = next((p for p in self.top.resolve().parents if p.name == arg), None)
            if d is None:
                raise ConfigError(f"{where}: $(find {arg}): package {arg!r} not found (give [model] packages "
                                  f"= {{ {arg} = \"folder\" }}, or set ROS_PACKAGE_PATH)")
            return str(Path(d).resolve())
        raise ConfigError(f"{where}: $({what} ...) is not read (only $(arg ...) and $(find ...): a robot file "
                          f"here does not depend on the environment)")

    def evaluate(self, body: str, scope: _Scope, where: str, depth: int = 0):
        def value(name):
            raw = scope.find("values", name)
            if raw is None:
                if scope.find("blocks", name) is not None:
                    raise ConfigError(f"{where}: ${{{body}}}: {name!r} is a block (use xacro:insert_block)")
                raise ConfigError(f"{where}: ${{{body}}}: no property {name!r}")
            if depth > MAX_DEPTH:
                raise ConfigError(f"{where}: ${{{body}}}: properties defined by each other without end")
            if not isinstance(raw, str):
                return raw
            v = self.subst(raw, scope, where, depth + 1)
            return _number(v) if isinstance(v, str) else v
        return _Expr(body, value, where).parse()

    # --- elements --------------------------------------------------------------------------
    @staticmethod
    def xacro_tag(el) -> str | None:
        tag = el.tag if isinstance(el.tag, str) else ""
        for ns in NAMESPACES:
            if tag.startswith("{" + ns + "}"):
                return tag[len(ns) + 2:]
        return None

    def file_root(self, path: Path, where: str):
        try:
            root = ET.parse(path).getroot()
        except OSError as e:
            raise ConfigError(f"{where}: cannot read {path}: {e.strerror}") from None
        except ET.ParseError as e:
            raise ConfigError(f"{where}: {path.name} is not well-formed XML ({e}; a xacro: prefix needs "
                              f"xmlns:xacro=\"http://www.ros.org/wiki/xacro\" on the robot)") from None
        return root

    def children(self, el, scope: _Scope, file: Path, depth: int) -> list:
        """The expansion of el's children, in order (a list of elements; text kept on them)."""
        out = []
        for child in list(el):
            out += self.element(child, scope, file, depth)
        return out

    def element(self, el, scope: _Scope, file: Path, depth: int) -> list:
        where = f"{file.name}"
        if depth > MAX_DEPTH:
            raise ConfigError(f"{where}: includes or macro calls nested deeper than {MAX_DEPTH}")
        if not isinstance(el.tag, str):          # a comment or processing instruction
            return []
        x = self.xacro_tag(el)
        if x is None:
            self.count += 1
            if self.count > MAX_ELEMENTS:
                raise ConfigError(f"{where}: the expansion writes more than {MAX_ELEMENTS} elements")
            new = ET.Element(el.tag, {k: _text(self.subst(v, scope, f"{where} <{el.tag} {k}>"))
                                      for k, v in el.attrib.items()})
            new.text = _text(self.subst(el.text, scope, where)) if el.text and el.text.strip() else el.text
            for c in self.children(el, scope, file, depth):
                new.append(c)
            new.tail = el.tail
            return [new]
        return getattr(self, "x_" + x, self.unknown)(el, scope, file, depth, x)

    def unknown(self, el, scope, file, depth, x):
        if scope.find("macros", x) is not None:
            return self.call(el, scope, file, depth, x)
        what = {"element": "xacro:element", "attribute": "xacro:attribute"}.get(x, f"xacro:{x}")
        raise ConfigError(f"{file.name}: {what} is not read here (no macro of that name either): expand the file "
                          f"with ROS's xacro and name the .urdf")

    def x_property(self, el, scope, file, depth, x):
        name = el.get("name")
        if not name:
            raise ConfigError(f"{file.name}: xacro:property without a name")
        target = scope
        if el.get("scope") == "parent" and scope.parent is not None:
            target = scope.parent
        elif el.get("scope") == "global":
            while target.parent is not None:
                target = target.parent
        if el.get("value") is not None:
            target.values[name] = el.get("value")
        elif el.get("default") is not None:
            if scope.find("values", name) is None:
                target.values[name] = el.get("default")
        else:
            target.blocks[name] = [c for c in list(el) if isinstance(c.tag, str)]
        return []

    def x_arg(self, el, scope, file, depth, x):
        name = el.get("name")
        if name not in self.args:
            if el.get("default") is None:
                raise ConfigError(f"{file.name}: xacro:arg {name!r} has no default (command-line arguments "
                                  f"are not taken)")
            self.args[name] = _text(self.subst(el.get("default"), scope, file.name))
        return []

    def x_include(self, el, scope, file, depth, x):
        fn = _text(self.subst(el.get("filename") or "", scope, file.name))
        if el.get("ns"):
            raise ConfigError(f"{file.name}: xacro:include ns= is not read")
        if fn.startswith("package://"):
            from codegen.plant.packages import resolve_uri
            path = resolve_uri(fn, self.packages, file, f"{file.name} xacro:include")
        else:
            path = Path(fn) if Path(fn).is_absolute() else file.parent / fn
        if not path.is_file():
            raise ConfigError(f"{file.name}: xacro:include {fn!r}: no file {path}")
        root = self.file_root(path, f"{file.name} xacro:include")
        return self.children(root, scope, path, depth + 1)

    def x_macro(self, el, scope, file, depth, x):
        name = el.get("name")
        if not name:
            raise ConfigError(f"{file.name}: xacro:macro without a name")
        scope.macros[name] = (el, file)
        return []

    def call(self, el, scope, file, depth, name):
        body, home = scope.find("macros", name)
        inner = _Scope(scope)
        given = dict(el.attrib)
        blocks = [c for c in list(el) if isinstance(c.tag, str)]
        for p in _params(body.get("params") or ""):
            if p.startswith("**"):
                inner.blocks[p[2:]] = blocks
                blocks = []
                continue
            if p.startswith("*"):
                if not blocks:
                    raise ConfigError(f"{file.name}: xacro:{name} needs a block for {p}")
                inner.blocks[p[1:]] = [blocks.pop(0)]
                continue
            pname, _, default = p.partition(":=")
            if len(default) > 1 and default[0] == default[-1] and default[0] in "'\"":
                default = default[1:-1]
            if pname in given:
                inner.values[pname] = _text(self.subst(given.pop(pname), scope, f"{file.name} xacro:{name}"))
            elif default.startswith("^"):
                up = scope.find("values", pname)
                if up is None and "|" not in default:
                    raise ConfigError(f"{file.name}: xacro:{name}: {pname}:=^ and no property {pname!r} outside")
                inner.values[pname] = up if up is not None else default.split("|", 1)[1]
            elif ":=" in p:
                inner.values[pname] = default
            else:
                raise ConfigError(f"{file.name}: xacro:{name} is called without its parameter {pname!r}")
        if given:
            raise ConfigError(f"{file.name}: xacro:{name} has no parameter {sorted(given)[0]!r}")
        return self.children(body, inner, home, depth + 1)

    def x_insert_block(self, el, scope, file, depth, x):
        name = _text(self.subst(el.get("name") or "", scope, file.name))
        block = scope.find("blocks", name)
        if block is None:
            raise ConfigError(f"{file.name}: xacro:insert_block {name!r}: no such block")
        out = []
        for b in block:
            out += self.element(b, scope, file, depth + 1)
        return out

    def truth(self, el, scope, file, x) -> bool:
        v = self.subst(el.get("value"), scope, f"{file.name} xacro:{x}")
        if isinstance(v, str):
            v = {"true": True, "false": False, "1": True, "0": False}.get(v.strip().lower(), v)
        if isinstance(v, (bool, int, float)) and not isinstance(v, str):
            return bool(v)
        raise ConfigError(f"{file.name}: xacro:{x} value={el.get('value')!r} is not true or false ({v!r})")

    def x_if(self, el, scope, file, depth, x):
        return self.children(el, scope, file, depth) if self.truth(el, scope, file, x) else []

    def x_unless(self, el, scope, file, depth, x):
        return [] if self.truth(el, scope, file, x) else self.children(el, scope, file, depth)


def expand(path: Path, packages: dict | None = None) -> str:
    """The URDF text of the ``.xacro`` file at ``path`` (see the module); ``packages``: package
    name -> folder for ``$(find ...)`` and ``package://`` includes."""
    path = Path(path)
    ex = _Expander(dict(packages or {}), path)
    root = ex.file_root(path, f"urdf {path.name}")
    if ex.xacro_tag(root) is not None or root.tag != "robot":
        raise ConfigError(f"{path.name}: the root element is <{root.tag}>, not <robot>")
    top = _Scope()
    out = ET.Element("robot", {k: _text(ex.subst(v, top, path.name)) for k, v in root.attrib.items()})
    out.text = root.text
    for c in ex.children(root, top, path, 0):
        out.append(c)
    return ET.tostring(out, encoding="unicode")


def read_urdf(path, packages: dict | None = None) -> str:
    """A robot file's URDF text: a ``.xacro`` expanded (`expand`), any other file as it is."""
    path = Path(path)
    if path.name.endswith(".xacro"):
        return expand(path, packages)
    try:
        return path.read_text()
    except OSError as e:
        raise ConfigError(f"urdf: cannot read {path}: {e.strerror}") from None
