"""Expressions of named signals: ``"clutch.tau*clutch.w_rel"``, ``"-load.w*60/(2*pi)"``.

The same text is evaluated on numbers (:class:`gearlib.Results`: ``res["clutch.tau*clutch.w_rel"]``,
``gearlib run --signals``) and on CasADi symbols (a sensitivity output such as
``gearlib sensitivity ... --of "clutch.tau*clutch.w_rel@2.0"``), so the derived signal and its
derivatives are the same function of the model's variables.

Grammar (a subset of Python's): numbers, signal names (dotted: ``clutch_low.w_rel``), the
constants ``pi`` and ``e``, ``+ - * / **``, parentheses and the functions of :data:`FUNCTIONS`.
"""
from __future__ import annotations

import ast
import math
import re

from .errors import GearlibError, did_you_mean

#: function name -> number of arguments
FUNCTIONS = {"abs": 1, "sqrt": 1, "exp": 1, "log": 1, "sin": 1, "cos": 1, "tan": 1, "tanh": 1,
             "atan": 1, "atan2": 2, "min": 2, "max": 2}
CONSTANTS = {"pi": math.pi, "e": math.e}

_NAME = re.compile(r"^[A-Za-z_][\w.\[\]]*$")
_OPS = (ast.Add, ast.Sub, ast.Mult, ast.Div, ast.Pow)


def is_expression(text) -> bool:
    """True unless ``text`` is a plain (dotted) name."""
    return isinstance(text, str) and not _NAME.match(text.strip())


def _numpy_ops():
    import numpy as np
    return {"abs": np.abs, "sqrt": np.sqrt, "exp": np.exp, "log": np.log, "sin": np.sin,
            "cos": np.cos, "tan": np.tan, "tanh": np.tanh, "atan": np.arctan,
            "atan2": np.arctan2, "min": np.minimum, "max": np.maximum}


def _casadi_ops():
    import casadi as ca
    return {"abs": ca.fabs, "sqrt": ca.sqrt, "exp": ca.exp, "log": ca.log, "sin": ca.sin,
            "cos": ca.cos, "tan": ca.tan, "tanh": ca.tanh, "atan": ca.atan, "atan2": ca.atan2,
            "min": ca.fmin, "max": ca.fmax}


def evaluate(text, lookup, on="numpy"):
    """The value of expression ``text``; ``lookup(name)`` gives a signal's value (an array or a
    CasADi expression) or raises KeyError; ``on``: "numpy" or "casadi"."""
    tree = _parse(text)
    funcs = _numpy_ops() if on == "numpy" else _casadi_ops()
    return _Evaluator(text, lookup, funcs).visit(tree.body)


def names(text):
    """The signal names ``text`` uses, in order of appearance."""
    out = []

    def visit(node):
        if isinstance(node, (ast.Name, ast.Attribute)):
            n = _dotted(node)
            if n and n not in CONSTANTS and n not in FUNCTIONS and n not in out:
                out.append(n)
            return  # the parts of a dotted name are no names of their own
        for child in ast.iter_child_nodes(node):
            if not (isinstance(node, ast.Call) and child is node.func):
                visit(child)
    visit(_parse(text).body)
    return out


def _parse(text):
    try:
        return ast.parse(text.strip(), mode="eval")
    except SyntaxError:
        raise GearlibError(f"expression {text!r}: cannot be read; write signal names, numbers, "
                           f"+ - * / ** and parentheses, e.g. clutch.tau*clutch.w_rel") from None


def _dotted(node):
    """``a.b.c`` of a Name/Attribute chain, or None."""
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if not isinstance(node, ast.Name):
        return None
    parts.append(node.id)
    return ".".join(reversed(parts))


class _Evaluator(ast.NodeVisitor):
    def __init__(self, text, lookup, funcs):
        self.text, self.lookup, self.funcs = text, lookup, funcs

    def _bad(self, what):
        raise GearlibError(f"expression {self.text!r}: {what} is not allowed; write signal "
                           f"names, numbers, + - * / **, parentheses and "
                           f"{', '.join(FUNCTIONS)}")

    def generic_visit(self, node):
        self._bad(type(node).__name__)

    def visit_Constant(self, node):
        if isinstance(node.value, bool) or not isinstance(node.value, (int, float)):
            self._bad(repr(node.value))
        return float(node.value)

    def visit_Name(self, node):
        return self._signal(node)

    def visit_Attribute(self, node):
        return self._signal(node)

    def _signal(self, node):
        name = _dotted(node)
        if name is None:
            self._bad("this name")
        if name in CONSTANTS:
            return CONSTANTS[name]
        try:
            return self.lookup(name)
        except KeyError as exc:
            raise GearlibError(f"expression {self.text!r}: {exc.args[0] if exc.args else name}"
                               ) from None

    def visit_UnaryOp(self, node):
        v = self.visit(node.operand)
        if isinstance(node.op, ast.USub):
            return -v
        if isinstance(node.op, ast.UAdd):
            return v
        self._bad(type(node.op).__name__)

    def visit_BinOp(self, node):
        if not isinstance(node.op, _OPS):
            self._bad(type(node.op).__name__)
        a, b = self.visit(node.left), self.visit(node.right)
        op = node.op
        return (a + b if isinstance(op, ast.Add) else a - b if isinstance(op, ast.Sub) else
                a * b if isinstance(op, ast.Mult) else a / b if isinstance(op, ast.Div) else a ** b)

    def visit_Call(self, node):
        name = node.func.id if isinstance(node.func, ast.Name) else None
        if name not in FUNCTIONS:
            raise GearlibError(f"expression {self.text!r}: unknown function {name!r}"
                               + did_you_mean(name, FUNCTIONS)
                               + f"; the functions are {', '.join(FUNCTIONS)}")
        if node.keywords or len(node.args) != FUNCTIONS[name]:
            raise GearlibError(f"expression {self.text!r}: {name}() takes "
                               f"{FUNCTIONS[name]} argument(s)")
        return self.funcs[name](*[self.visit(a) for a in node.args])
