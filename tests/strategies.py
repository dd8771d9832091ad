"""Hypothesis strategies shared by the test files."""

from hypothesis import strategies as st

# random expressions of the scene language (`jaxrod.io.parse_expression`): numbers, s, constants,
# the four operations, every function, integer, real and expression powers
_number = st.floats(-9.0, 9.0, allow_nan=False, allow_infinity=False).map(lambda x: f"({x!r})")
_atom = st.one_of(st.just("s"), st.just("s"), _number, st.sampled_from(["pi", "e", "2", "0.5"]))
_FUNCS = ["exp", "log", "sin", "cos", "tan", "sinh", "cosh", "tanh", "sqrt", "abs"]


def _extend(child):
    return st.one_of(
        st.tuples(child, st.sampled_from(["+", "-", "*", "/"]), child).map(
            lambda t: f"({t[0]} {t[1]} {t[2]})"
        ),
        st.tuples(st.sampled_from(_FUNCS), child).map(lambda t: f"{t[0]}({t[1]})"),
        st.tuples(child, st.integers(-3, 5)).map(lambda t: f"({t[0]})^{t[1]}"),
        st.tuples(child, st.floats(-2.5, 2.5, allow_nan=False)).map(
            lambda t: f"({t[0]})^({t[1]!r})"
        ),
        st.tuples(child, child).map(lambda t: f"({t[0]})^({t[1]})"),
    )


EXPRESSIONS = st.recursive(_atom, _extend, max_leaves=7)
