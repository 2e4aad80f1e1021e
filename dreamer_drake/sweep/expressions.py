"""A small, safe expression language for sweep files, parsed with Python's `ast` and
evaluated by walking the tree (never `eval`).

Two kinds:
  rule   a pass rule over metric names: names, numbers, True/False, comparisons
         (< <= > >= == !=, chained), and / or / not, parentheses, unary minus.
         A comparison with a missing value (a metric that does not apply, None) is
         false; a bare missing name is false.
  value  a derived value over parameter names: numbers, names, + - * / ** %, unary
         minus, lists [a, b, ...] and the functions of FUNCTIONS.
"""

import ast
import math
import operator

FUNCTIONS = {
    "sin": math.sin, "cos": math.cos, "tan": math.tan, "asin": math.asin,
    "acos": math.acos, "atan": math.atan, "atan2": math.atan2, "hypot": math.hypot,
    "sqrt": math.sqrt, "radians": math.radians, "degrees": math.degrees,
    "abs": abs, "min": min, "max": max, "round": round,
}
_COMPARE = {ast.Lt: operator.lt, ast.LtE: operator.le, ast.Gt: operator.gt,
            ast.GtE: operator.ge, ast.Eq: operator.eq, ast.NotEq: operator.ne}
_BINARY = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
           ast.Div: operator.truediv, ast.Pow: operator.pow, ast.Mod: operator.mod}
_RULE_NODES = "names, numbers, comparisons, and / or / not"
_VALUE_NODES = ("names, numbers, + - * / ** %, lists and the functions "
                f"{sorted(FUNCTIONS)}")


class ExpressionError(ValueError):
    """A bad expression; the message is one line naming where it is and what is wrong."""


class Expression:
    """A parsed expression. `names`: the names it may use (others are an error naming
    them and the known ones); `noun`: what a name is, for the message ('metric')."""

    def __init__(self, text, *, kind: str, names, where: str, noun: str = "name"):
        if kind not in ("rule", "value"):
            raise ValueError(f"unknown expression kind '{kind}'")
        self.text, self.kind, self.where = str(text), kind, where
        if not isinstance(text, (str, int, float)):
            raise ExpressionError(f"{where}: expected an expression, got {text!r}")
        try:
            tree = ast.parse(self.text.strip(), mode="eval")
        except SyntaxError as e:
            raise ExpressionError(f"{where}: '{self.text}' is not an expression "
                                  f"({e.msg} at column {e.offset})") from None
        self._tree = tree.body
        self.names_used = []
        self._check(self._tree)
        known = set(names)
        unknown = [n for n in self.names_used if n not in known]
        if unknown:
            raise ExpressionError(f"{where}: unknown {noun} '{unknown[0]}' in '{self.text}'; "
                                  f"the {noun}s are {sorted(known)}")

    def _bad(self, node, why=None):
        allowed = _RULE_NODES if self.kind == "rule" else _VALUE_NODES
        piece = ast.get_source_segment(self.text.strip(), node) or type(node).__name__
        raise ExpressionError(f"{self.where}: '{piece}' is not allowed in '{self.text}'"
                              f"{' (' + why + ')' if why else ''}; only {allowed}")

    def _check(self, node):
        if isinstance(node, ast.Name):
            if node.id not in self.names_used:
                self.names_used.append(node.id)
        elif isinstance(node, ast.Constant):
            if not isinstance(node.value, (int, float)):  # bool is an int
                self._bad(node, "only numbers")
        elif isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            self._check(node.operand)
        elif self.kind == "rule" and isinstance(node, ast.BoolOp):
            for v in node.values:
                self._check(v)
        elif self.kind == "rule" and isinstance(node, ast.UnaryOp) and \
                isinstance(node.op, ast.Not):
            self._check(node.operand)
        elif self.kind == "rule" and isinstance(node, ast.Compare):
            if not all(type(op) in _COMPARE for op in node.ops):
                self._bad(node, "comparisons are < <= > >= == !=")
            for v in [node.left] + node.comparators:
                self._check(v)
        elif self.kind == "value" and isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
            self._check(node.left)
            self._check(node.right)
        elif self.kind == "value" and isinstance(node, (ast.List, ast.Tuple)):
            for v in node.elts:
                self._check(v)
        elif self.kind == "value" and isinstance(node, ast.Call):
            if not isinstance(node.func, ast.Name) or node.func.id not in FUNCTIONS \
                    or node.keywords:
                self._bad(node, "an unknown function")
            for v in node.args:
                self._check(v)
        else:
            self._bad(node)

    def __call__(self, values: dict):
        """The expression's value for `values` (name -> value); a rule gives a bool."""
        try:
            out = self._eval(self._tree, values)
        except (ArithmeticError, ValueError, TypeError) as e:
            raise ExpressionError(f"{self.where}: '{self.text}' failed for "
                                  f"{ {n: values.get(n) for n in self.names_used} }: {e}") from None
        return bool(out) if self.kind == "rule" else out

    def _eval(self, node, values):
        if isinstance(node, ast.Name):
            return values.get(node.id)
        if isinstance(node, ast.Constant):
            return node.value
        if isinstance(node, ast.UnaryOp):
            x = self._eval(node.operand, values)
            if isinstance(node.op, ast.Not):
                return not x
            if x is None:
                return None
            return -x if isinstance(node.op, ast.USub) else +x
        if isinstance(node, ast.BoolOp):
            if isinstance(node.op, ast.And):
                return all(self._eval(v, values) for v in node.values)
            return any(self._eval(v, values) for v in node.values)
        if isinstance(node, ast.Compare):
            left = self._eval(node.left, values)
            for op, right_node in zip(node.ops, node.comparators):
                right = self._eval(right_node, values)
                if left is None or right is None or not _COMPARE[type(op)](left, right):
                    return False
                left = right
            return True
        if isinstance(node, ast.BinOp):
            return _BINARY[type(node.op)](self._eval(node.left, values),
                                          self._eval(node.right, values))
        if isinstance(node, (ast.List, ast.Tuple)):
            return [self._eval(v, values) for v in node.elts]
        if isinstance(node, ast.Call):
            return FUNCTIONS[node.func.id](*(self._eval(v, values) for v in node.args))
        raise ExpressionError(f"{self.where}: cannot evaluate '{self.text}'")
