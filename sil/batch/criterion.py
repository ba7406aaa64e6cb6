"""Pass/fail criteria over summary metrics, parsed safely (no eval of arbitrary code).

A criterion is a Python-syntax boolean expression of comparisons between metric names
and numbers, e.g. ``cones_struck == 0 and peak_sideslip_deg < 6``; ``and``, ``or``,
``not``, parentheses, chained comparisons (``0 < x <= 1``), unary minus, ``true`` /
``false`` and dotted names of nested metrics (``bus_check.ok``, ``ecu_step_ms.p99``) are
allowed, nothing else (no calls, attributes of objects, subscripts, arithmetic or
strings). The tree is checked against a whitelist of node types and the names against
the metrics a run will have before anything runs. A metric that is None in a summary
(not computable for that run) makes every comparison with it false.
"""

from __future__ import annotations

import ast
import operator
from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass, field
from typing import Any, cast

from sil.batch.params import SpecError

_COMPARE: dict[type, Callable[[Any, Any], Any]] = {
    ast.Eq: operator.eq, ast.NotEq: operator.ne, ast.Lt: operator.lt,
    ast.LtE: operator.le, ast.Gt: operator.gt, ast.GtE: operator.ge,
}
_LITERALS = {"true": True, "false": False, "True": True, "False": False}

Node = Callable[[Mapping[str, object]], object]


class CriterionError(SpecError):
    """A criterion that is not allowed or names unknown metrics."""


def _dotted(node: ast.expr) -> str | None:
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        base = _dotted(node.value)
        return f"{base}.{node.attr}" if base else None
    return None


@dataclass
class Criterion:
    """A parsed criterion: ``names`` it reads, ``__call__(metrics) -> bool``."""

    text: str
    names: set[str] = field(default_factory=set)
    _fn: Node | None = None

    @classmethod
    def parse(cls, text: str, known: Collection[str] | None = None) -> Criterion:
        """Parse ``text``; with ``known``, every name must be one of them."""
        text = text.strip()
        if not text:
            raise CriterionError("empty criterion")
        try:
            tree = ast.parse(text, mode="eval")
        except SyntaxError as exc:
            raise CriterionError(f"criterion {text!r}: syntax error at column "
                                 f"{exc.offset}: {exc.msg}") from None
        crit = cls(text)
        crit._fn = crit._compile(tree.body)
        if known is not None:
            unknown = sorted(crit.names - set(known))
            if unknown:
                raise CriterionError(
                    f"criterion {text!r}: unknown metric(s) {', '.join(unknown)}; "
                    f"metrics: {', '.join(sorted(known))}")
        return crit

    def __call__(self, metrics: Mapping[str, object]) -> bool:
        assert self._fn is not None
        return bool(self._fn(metrics))

    def _compile(self, node: ast.expr) -> Node:
        if isinstance(node, ast.BoolOp):
            parts = [self._compile(v) for v in node.values]
            if isinstance(node.op, ast.And):
                return lambda m: all(bool(p(m)) for p in parts)
            return lambda m: any(bool(p(m)) for p in parts)
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.Not):
            inner = self._compile(node.operand)
            return lambda m: not bool(inner(m))
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub | ast.UAdd):
            inner = self._value(node.operand)
            sign = -1 if isinstance(node.op, ast.USub) else 1
            return lambda m: None if (v := inner(m)) is None else sign * cast(float, v)
        if isinstance(node, ast.Compare):
            terms = [self._value(node.left)] + [self._value(c) for c in node.comparators]
            ops = []
            for op in node.ops:
                if type(op) not in _COMPARE:
                    raise CriterionError(f"criterion {self.text!r}: operator "
                                         f"{type(op).__name__} not allowed")
                ops.append(_COMPARE[type(op)])

            def compare(m: Mapping[str, object]) -> bool:
                values = [t(m) for t in terms]
                if any(v is None for v in values):
                    return False
                return all(op(a, b) for op, a, b in zip(ops, values, values[1:], strict=False))

            return compare
        return self._value(node)

    def _value(self, node: ast.expr) -> Node:
        if isinstance(node, ast.Constant):
            v = node.value
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise CriterionError(f"criterion {self.text!r}: only numbers are allowed "
                                     f"as constants, not {v!r}")
            return lambda m: v
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub | ast.UAdd):
            return self._compile(node)
        if isinstance(node, ast.Compare | ast.BoolOp) or (
                isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.Not)):
            return self._compile(node)
        name = _dotted(node) if isinstance(node, ast.Name | ast.Attribute) else None
        if name is not None:
            if name in _LITERALS:
                literal = _LITERALS[name]
                return lambda m: literal
            self.names.add(name)
            return lambda m: _metric(m, name)
        raise CriterionError(f"criterion {self.text!r}: {type(node).__name__} not allowed "
                             "(only comparisons, and/or/not, metric names and numbers)")


def _metric(metrics: Mapping[str, object], name: str) -> object:
    v = metrics.get(name)
    if isinstance(v, float) and v != v:
        return None
    return v
