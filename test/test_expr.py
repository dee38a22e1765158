"""Restricted expression parser: values, polynomial form and rejected input."""

import math
import re

import numpy as np
import pytest

from pc_robust_ros.core.expr import ExpressionError, parse_expression

NAMES = ('d', 'e')


@pytest.mark.parametrize(('text', 'env', 'value'), [
    ('-7.2748*(1+0.4*d)', {'d': 1.0}, -7.2748 * 1.4),
    ('1 + 2*3 - 4/8', {}, 6.5),
    ('-d**2', {'d': 3.0}, -9.0),        # ** binds tighter than unary minus
    ('d**-1', {'d': 4.0}, 0.25),
    ('(d + e)**(2)', {'d': 1.0, 'e': 2.0}, 9.0),
    ('exp(0) + sqrt(4) + cos(pi)', {}, 2.0),
    ('1e-3 + .5 + 5.', {}, 5.501),
])
def test_values(text, env, value):
    assert float(parse_expression(text, NAMES).evaluate(env)) == pytest.approx(value, rel=1e-15)


def test_vectorised_evaluation():
    e = parse_expression('0.9276*(1 + 0.4*d)', NAMES)
    d = np.linspace(-1, 1, 5)
    np.testing.assert_allclose(e.evaluate({'d': d}), 0.9276 * (1 + 0.4 * d), rtol=1e-15)


def test_polynomial_form():
    assert parse_expression('-7.2748*(1+0.4*d)', NAMES).polynomial(NAMES) == pytest.approx(
        {(0, 0): -7.2748, (1, 0): -7.2748 * 0.4})
    assert parse_expression('(d - e)**2', NAMES).polynomial(NAMES) == pytest.approx(
        {(2, 0): 1.0, (1, 1): -2.0, (0, 2): 1.0})
    assert parse_expression('d/2', NAMES).polynomial(NAMES) == {(1, 0): 0.5}
    # Not polynomials: a function of a parameter, a division by one, a negative power.
    for text in ('sin(d)', '1/d', 'd**-2'):
        assert parse_expression(text, NAMES).polynomial(NAMES) is None
    # A function of a constant is folded.
    assert parse_expression('exp(0)*d', NAMES).polynomial(NAMES) == {(1, 0): 1.0}


@pytest.mark.parametrize(('text', 'fragment'), [
    ('__import__', "unknown name '__import__'"),
    ("__import__('os').system('true')", 'unexpected character'),
    ('d**0.5', 'must be an integer'),
    ('d**e', 'must be an integer'),
    ('nan', "unknown name 'nan'"),
    ('inf*d', "unknown name 'inf'"),
    ('x + 1', "unknown name 'x'"),
    ('sinh(d)', "unknown function 'sinh'"),
    ('d.real', "unexpected character '.'"),
    ('d[0]', "unexpected character '['"),
    ('1 +', 'unexpected end'),
    ('(d', "expected ')'"),
    ('', 'empty expression'),
    ('d**99', 'exceeds the limit'),
    ('1e999', 'not finite'),
    ('lambda: 0', "unexpected character ':'"),
    ('2**3**2', 'unexpected'),          # exponents are integer literals only
])
def test_rejected(text, fragment):
    with pytest.raises(ExpressionError, match=re.escape(fragment)):
        parse_expression(text, NAMES)


def test_numbers_pass_through_but_not_nan():
    assert float(parse_expression(2.5, NAMES).evaluate({})) == 2.5
    with pytest.raises(ExpressionError, match='not finite'):
        parse_expression(math.nan, NAMES)
    with pytest.raises(ExpressionError, match='expected a number'):
        parse_expression(True, NAMES)
