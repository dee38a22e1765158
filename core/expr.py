"""Restricted arithmetic expressions for uncertain matrix entries.

Entries of A(Δ) and B(Δ) are written as a paper writes them, for example
``"-7.2748*(1+0.4*d)"``. They are parsed by a small recursive-descent parser
that accepts only numbers, declared parameter names, ``+ - * /``, ``**`` with
an integer exponent, parentheses and a few named functions. Nothing is ever
passed to :func:`eval`.

Grammar (Python precedence, ``**`` binds tighter than unary minus)::

    expr   := term (('+' | '-') term)*
    term   := unary (('*' | '/') unary)*
    unary  := ('+' | '-') unary | power
    power  := atom ('**' exponent)?
    exponent := ('+' | '-')? INTEGER | '(' ('+' | '-')? INTEGER ')'
    atom   := NUMBER | NAME | FUNC '(' expr ')' | '(' expr ')'
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import ModelError

__all__ = ['shorten', 'ExpressionError', 'Expr', 'parse_expression', 'FUNCTIONS']

#: Named functions an expression may call, with their numpy implementation.
FUNCTIONS: dict[str, Callable[[NDArray[np.float64]], NDArray[np.float64]]] = {
    'exp': np.exp,
    'log': np.log,
    'sqrt': np.sqrt,
    'sin': np.sin,
    'cos': np.cos,
    'tanh': np.tanh,
}

#: Named constants an expression may use.
CONSTANTS = {'pi': math.pi}

_MAX_EXPONENT = 64
_MAX_LENGTH = 2000
#: Nesting (parentheses, calls, signs) at most: the parser and the evaluation recurse once
#: a level; 200 nested parentheses ended in RecursionError, which took a node down.
_MAX_DEPTH = 50

_TOKEN = re.compile(
    r'\s*(?:'
    r'(?P<num>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)'
    r'|(?P<name>[A-Za-z_][A-Za-z_0-9]*)'
    r'|(?P<op>\*\*|[-+*/()])'
    r')'
)


class ExpressionError(ModelError):
    """An entry expression that cannot be parsed or evaluated."""


def shorten(value: Any, limit: int = 80) -> str:
    """Return ``repr(value)``, cut to ``limit`` characters for an error message."""
    text = repr(value)
    return text if len(text) <= limit else f'{text[:limit - 25]}... ({len(text)} characters)'


Polynomial = dict[tuple[int, ...], float]


@dataclass(frozen=True)
class Expr:
    """A parsed expression: an immutable syntax tree.

    ``kind`` is one of ``num, var, neg, add, sub, mul, div, pow, call``.
    """

    kind: str
    value: float = 0.0
    name: str = ''
    args: tuple[Expr, ...] = ()

    # -- inspection ---------------------------------------------------------
    def names(self) -> frozenset[str]:
        """Return the parameter names the expression depends on."""
        if self.kind == 'var':
            return frozenset([self.name])
        out: frozenset[str] = frozenset()
        for a in self.args:
            out |= a.names()
        return out

    def is_constant(self) -> bool:
        """Return True when the expression depends on no parameter."""
        return not self.names()

    def __str__(self) -> str:
        k = self.kind
        if k == 'num':
            return repr(self.value)
        if k == 'var':
            return self.name
        if k == 'neg':
            return f'(-{self.args[0]})'
        if k == 'call':
            return f'{self.name}({self.args[0]})'
        if k == 'pow':
            return f'({self.args[0]}**{int(self.value)})'
        sym = {'add': '+', 'sub': '-', 'mul': '*', 'div': '/'}[k]
        return f'({self.args[0]}{sym}{self.args[1]})'

    # -- evaluation ---------------------------------------------------------
    def evaluate(self, env: Mapping[str, NDArray[np.float64] | float]) -> NDArray[np.float64]:
        """Evaluate elementwise, with ``env`` mapping each name to an array.

        Parameters
        ----------
        env
            Values of the parameters, all broadcastable to one shape.

        Returns
        -------
        numpy.ndarray
            The value, broadcast to the common shape of the inputs.
        """
        k = self.kind
        if k == 'num':
            return np.asarray(self.value, dtype=float)
        if k == 'var':
            return np.asarray(env[self.name], dtype=float)
        if k == 'neg':
            return -self.args[0].evaluate(env)
        if k == 'call':
            with np.errstate(all='ignore'):
                return FUNCTIONS[self.name](self.args[0].evaluate(env))
        a = self.args[0].evaluate(env)
        if k == 'pow':
            with np.errstate(all='ignore'):
                return np.power(a, float(self.value))
        b = self.args[1].evaluate(env)
        with np.errstate(all='ignore'):
            if k == 'add':
                return a + b
            if k == 'sub':
                return a - b
            if k == 'mul':
                return a * b
            return a / b

    def polynomial(self, order: tuple[str, ...]) -> Polynomial | None:
        """Return the expression as a polynomial, or None if it is not one.

        Parameters
        ----------
        order
            The parameter names, fixing the meaning of each exponent slot.

        Returns
        -------
        dict or None
            ``{exponents: coefficient}``, where ``exponents`` is a tuple of
            non-negative integers in the order of ``order``. None when the
            expression divides by, takes a negative power of, or applies a
            function to, a non-constant.
        """
        d = len(order)
        zero = (0,) * d
        k = self.kind
        if self.is_constant():
            v = float(self.evaluate({}))
            return {zero: v} if v != 0.0 else {}
        if k == 'var':
            e = [0] * d
            e[order.index(self.name)] = 1
            return {tuple(e): 1.0}
        if k == 'neg':
            p = self.args[0].polynomial(order)
            return None if p is None else {e: -c for e, c in p.items()}
        if k == 'call':
            return None
        if k == 'pow':
            n = int(self.value)
            if n < 0:
                return None
            p = self.args[0].polynomial(order)
            if p is None:
                return None
            out: Polynomial = {zero: 1.0}
            for _ in range(n):
                out = _poly_mul(out, p)
            return out
        pa = self.args[0].polynomial(order)
        if k == 'div':
            if not self.args[1].is_constant() or pa is None:
                return None
            den = float(self.args[1].evaluate({}))
            return {e: c / den for e, c in pa.items()}
        pb = self.args[1].polynomial(order)
        if pa is None or pb is None:
            return None
        if k == 'mul':
            return _poly_mul(pa, pb)
        sign = 1.0 if k == 'add' else -1.0
        out = dict(pa)
        for e, c in pb.items():
            out[e] = out.get(e, 0.0) + sign * c
        return {e: c for e, c in out.items() if c != 0.0}


def _poly_mul(p: Polynomial, q: Polynomial) -> Polynomial:
    out: Polynomial = {}
    for ea, ca in p.items():
        for eb, cb in q.items():
            e = tuple(x + y for x, y in zip(ea, eb, strict=True))
            out[e] = out.get(e, 0.0) + ca * cb
    return {e: c for e, c in out.items() if c != 0.0}


class _Parser:
    def __init__(self, text: str, names: frozenset[str]):
        self.text = text
        self.names = names
        self.tokens: list[tuple[str, str, int]] = []
        pos = 0
        while pos < len(text):
            if text[pos:].strip() == '':
                break
            m = _TOKEN.match(text, pos)
            if not m or m.end() == pos:
                bad = text[pos:].lstrip()[:1]
                raise ExpressionError(f'unexpected character {bad!r} at position {pos}')
            kind = m.lastgroup or ''
            self.tokens.append((kind, m.group(kind), m.start(kind)))
            pos = m.end()
        self.i = 0
        self.depth = 0

    def nest(self, pos: int) -> None:
        self.depth += 1
        if self.depth > _MAX_DEPTH:
            raise ExpressionError(f'nested deeper than {_MAX_DEPTH} levels at position {pos}')

    def peek(self) -> tuple[str, str, int] | None:
        return self.tokens[self.i] if self.i < len(self.tokens) else None

    def take(self) -> tuple[str, str, int]:
        tok = self.peek()
        if tok is None:
            raise ExpressionError('unexpected end of expression')
        self.i += 1
        return tok

    def expect(self, op: str) -> None:
        if self.peek() is None:
            raise ExpressionError(f'expected {op!r} before the end of the expression')
        tok = self.take()
        if tok[1] != op or tok[0] != 'op':
            raise ExpressionError(f'expected {op!r} at position {tok[2]}, got {tok[1]!r}')

    def parse(self) -> Expr:
        if not self.tokens:
            raise ExpressionError('empty expression')
        e = self.expr()
        tok = self.peek()
        if tok is not None:
            raise ExpressionError(f'unexpected {tok[1]!r} at position {tok[2]}')
        return e

    def expr(self) -> Expr:
        e = self.term()
        while (tok := self.peek()) and tok[0] == 'op' and tok[1] in '+-':
            self.take()
            e = Expr('add' if tok[1] == '+' else 'sub', args=(e, self.term()))
        return e

    def term(self) -> Expr:
        e = self.unary()
        while (tok := self.peek()) and tok[0] == 'op' and tok[1] in ('*', '/'):
            self.take()
            e = Expr('mul' if tok[1] == '*' else 'div', args=(e, self.unary()))
        return e

    def unary(self) -> Expr:
        tok = self.peek()
        if tok and tok[0] == 'op' and tok[1] in '+-':
            self.take()
            self.nest(tok[2])
            inner = self.unary()
            self.depth -= 1
            return inner if tok[1] == '+' else Expr('neg', args=(inner,))
        return self.power()

    def power(self) -> Expr:
        base = self.atom()
        tok = self.peek()
        if tok and tok[0] == 'op' and tok[1] == '**':
            self.take()
            n = self.exponent()
            return Expr('pow', value=float(n), args=(base,))
        return base

    def exponent(self) -> int:
        paren = False
        tok = self.take()
        if tok[0] == 'op' and tok[1] == '(':
            paren = True
            tok = self.take()
        sign = 1
        if tok[0] == 'op' and tok[1] in '+-':
            sign = -1 if tok[1] == '-' else 1
            tok = self.take()
        if tok[0] != 'num' or not re.fullmatch(r'\d+', tok[1]):
            raise ExpressionError(
                f'exponent at position {tok[2]} must be an integer, got {tok[1]!r}'
            )
        n = sign * int(tok[1])
        if abs(n) > _MAX_EXPONENT:
            raise ExpressionError(f'exponent {n} exceeds the limit of {_MAX_EXPONENT}')
        if paren:
            self.expect(')')
        return n

    def atom(self) -> Expr:
        tok = self.take()
        kind, text, pos = tok
        if kind == 'num':
            return Expr('num', value=float(text))
        if kind == 'name':
            nxt = self.peek()
            if nxt and nxt[1] == '(' and nxt[0] == 'op':
                if text not in FUNCTIONS:
                    raise ExpressionError(
                        f'unknown function {text!r} at position {pos}; '
                        f'allowed: {", ".join(sorted(FUNCTIONS))}'
                    )
                self.take()
                self.nest(pos)
                arg = self.expr()
                self.expect(')')
                self.depth -= 1
                return Expr('call', name=text, args=(arg,))
            if text in self.names:
                return Expr('var', name=text)
            if text in CONSTANTS:
                return Expr('num', value=CONSTANTS[text])
            declared = ', '.join(sorted(self.names)) or 'none'
            raise ExpressionError(
                f'unknown name {text!r} at position {pos} (declared parameters: {declared})'
            )
        if kind == 'op' and text == '(':
            self.nest(pos)
            e = self.expr()
            self.expect(')')
            self.depth -= 1
            return e
        raise ExpressionError(f'unexpected {text!r} at position {pos}')


def parse_expression(text: str | float | int, names: tuple[str, ...] | frozenset[str]) -> Expr:
    """Parse one matrix entry.

    Parameters
    ----------
    text
        The entry: a number, or an expression string in the parameter names.
    names
        The declared parameter names.

    Returns
    -------
    Expr
        The parsed expression.

    Raises
    ------
    ExpressionError
        If the text is not a valid restricted expression, uses an undeclared
        name, a non-integer power, or is not finite.

    Examples
    --------
    >>> e = parse_expression('-7.2748*(1+0.4*d)', ('d',))
    >>> round(float(e.evaluate({'d': 1.0})), 5)
    -10.18472
    """
    if isinstance(text, bool):
        raise ExpressionError(f'expected a number or an expression, got {text!r}')
    if isinstance(text, (int, float, np.floating, np.integer)):
        v = float(text)
        if not math.isfinite(v):
            raise ExpressionError(f'entry is not finite: {v!r}')
        return Expr('num', value=v)
    if not isinstance(text, str):
        raise ExpressionError(f'expected a number or an expression, got {type(text).__name__}')
    if len(text) > _MAX_LENGTH:
        raise ExpressionError(f'expression of {len(text)} characters, longer than the limit '
                              f'of {_MAX_LENGTH}')
    e = _Parser(text, frozenset(names)).parse()
    if e.is_constant():
        v = float(e.evaluate({}))
        if not math.isfinite(v):
            raise ExpressionError(f'{text!r} is not finite')
    return e
