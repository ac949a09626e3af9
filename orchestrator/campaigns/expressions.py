"""A small safe evaluator for the campaign file's ``set`` expressions: arithmetic on numbers and
factor names, parentheses, and a few named functions. Never Python's ``eval``: the text is parsed
into a syntax tree and only the nodes below are evaluated; anything else is refused with the
reason. Numbers are floats, the functions' results too (an integer power cannot run away: a float
power overflows at once), the tree at most MAX_DEPTH deep, results must be finite.
"""
from __future__ import annotations

import ast
import math
import operator

FUNCTIONS = {
    "sqrt": math.sqrt, "exp": math.exp, "log": math.log, "log10": math.log10,
    "sin": math.sin, "cos": math.cos, "tan": math.tan, "atan2": math.atan2,
    "radians": math.radians, "degrees": math.degrees, "abs": abs, "min": min, "max": max,
    "floor": math.floor, "ceil": math.ceil,
}
CONSTANTS = {"pi": math.pi, "e": math.e}
_BINARY = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
           ast.Div: operator.truediv, ast.Pow: operator.pow, ast.Mod: operator.mod,
           ast.FloorDiv: operator.floordiv}
_UNARY = {ast.UAdd: operator.pos, ast.USub: operator.neg}
MAX_LENGTH = 1000
MAX_DEPTH = 50  # nested operations; far beyond any formula, far below Python's recursion limit


class ExpressionError(ValueError):
    """Why an expression is refused or cannot be evaluated."""


def names(text: str) -> set[str]:
    """The names an expression uses (factors and constants), after checking its syntax."""
    tree = _parse(text)
    return {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)} - set(FUNCTIONS)


def evaluate(text: str, values: dict[str, float]) -> float:
    """The value of ``text`` with the factor ``values``; ``ExpressionError`` if it is not allowed."""
    tree = _parse(text)
    try:
        result = float(_eval(tree.body, values))
    except ExpressionError:
        raise
    except OverflowError:
        raise ExpressionError(f"{_short(text)} overflows: valid is a finite number (|x| < 1.8e308)") from None
    except (ZeroDivisionError, ValueError, TypeError) as err:
        raise ExpressionError(f"{_short(text)} cannot be evaluated: {err}") from None
    if not math.isfinite(result):
        raise ExpressionError(f"{text!r} = {result}: valid is a finite number")
    return result


def _parse(text: str) -> ast.Expression:
    if len(text) > MAX_LENGTH:
        raise ExpressionError(f"expression of {len(text)} characters: at most {MAX_LENGTH}")
    try:
        tree = ast.parse(text, mode="eval")
    except (SyntaxError, ValueError) as err:
        raise ExpressionError(f"{text!r} is not an arithmetic expression: {err.msg if hasattr(err, 'msg') else err}") from None
    except (RecursionError, MemoryError):
        raise ExpressionError(f"{_short(text)} is nested too deeply: at most {MAX_DEPTH} levels") from None
    depth = _depth(tree)
    if depth > MAX_DEPTH:
        raise ExpressionError(f"{_short(text)} is nested {depth} levels deep: at most {MAX_DEPTH}")
    for node in ast.walk(tree):
        if isinstance(node, (ast.Expression, ast.BinOp, ast.UnaryOp, ast.Load, ast.Name, ast.Call)
                      + tuple(_BINARY) + tuple(_UNARY)):
            continue
        if isinstance(node, ast.Constant) and type(node.value) in (int, float):
            continue
        raise ExpressionError(f"{text!r}: {type(node).__name__} is not allowed; an expression may use "
                              f"numbers, factor names, + - * / // % **, parentheses and "
                              f"{', '.join(sorted(FUNCTIONS))}")
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            if not isinstance(node.func, ast.Name) or node.func.id not in FUNCTIONS or node.keywords:
                what = node.func.id if isinstance(node.func, ast.Name) else type(node.func).__name__
                raise ExpressionError(f"{text!r}: {what}(...) is not allowed; functions: "
                                      f"{', '.join(sorted(FUNCTIONS))} (positional arguments)")
    return tree


def _short(text: str) -> str:
    return repr(text) if len(text) <= 60 else repr(text[:57] + "...")


def _depth(tree) -> int:
    """The deepest nesting of the tree's nodes, without recursion."""
    deepest, stack = 0, [(tree, 1)]
    while stack:
        node, d = stack.pop()
        deepest = max(deepest, d)
        stack.extend((child, d + 1) for child in ast.iter_child_nodes(node)
                     if not isinstance(child, (ast.Load, ast.operator, ast.unaryop)))
    return deepest


def _eval(node, values):
    if isinstance(node, ast.Constant):
        return float(node.value)
    if isinstance(node, ast.Name):
        if node.id in values:
            return float(values[node.id])
        if node.id in CONSTANTS:
            return CONSTANTS[node.id]
        raise ExpressionError(f"unknown name {node.id!r}; known: {', '.join(sorted(values) + sorted(CONSTANTS))}")
    if isinstance(node, ast.BinOp):
        left, right = _eval(node.left, values), _eval(node.right, values)
        if isinstance(node.op, ast.Pow) and abs(right) > 1e4:
            raise ExpressionError(f"exponent {right:g} is too large (at most 1e4)")
        return _BINARY[type(node.op)](left, right)
    if isinstance(node, ast.UnaryOp):
        return _UNARY[type(node.op)](_eval(node.operand, values))
    if isinstance(node, ast.Call):
        return float(FUNCTIONS[node.func.id](*[_eval(a, values) for a in node.args]))
    raise ExpressionError(f"{type(node).__name__} is not allowed")  # _parse let nothing else through


def render(template: str, values: dict) -> str:
    """A text template with ``{factor}`` fields (string parameters, e.g. a profile table)."""
    out, i = [], 0
    while i < len(template):
        c = template[i]
        if c == "{":
            j = template.find("}", i)
            if j < 0:
                raise ExpressionError(f"{template!r}: '{{' without '}}'")
            name = template[i + 1:j].strip()
            if name not in values:
                raise ExpressionError(f"{template!r}: unknown factor {{{name}}}; factors: {', '.join(sorted(values))}")
            v = values[name]
            out.append(repr(float(v)) if isinstance(v, float) else str(v))
            i = j + 1
        else:
            out.append(c)
            i += 1
    return "".join(out)
