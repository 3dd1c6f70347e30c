"""Numbers to and from text (armplan.io.numtext): the vectorized formatting against Python's
``%`` formatting, byte for byte, and the C reader against ``float``, bit for bit, on seeded
random values and on the hard cases (decimal ties, values next to powers of ten, midpoints
between doubles, zeros, tiny, huge and non-finite values); the texts the reader must decline.
"""

from __future__ import annotations

import io
from decimal import Decimal

import numpy as np
import pytest

from armplan.io.numtext import c_reader, g_fields, join_rows, parse_table, text_fields

SEED = 20261218


def _texts(fields: np.ndarray) -> list[str]:
    return [bytes(r[r != 0]).decode("ascii") for r in fields]


def _hard_values(rng) -> np.ndarray:
    base = 10.0 ** np.arange(-30, 31)
    near = [base * (1 - j * 10.0 ** -d) for d in range(1, 17) for j in (1, 5, 9)]
    near += [base * (1 + j * 10.0 ** -d) for d in range(1, 17) for j in (1, 5)]
    near += [np.nextafter(base, 0), np.nextafter(base, np.inf)]
    ties = [(np.arange(1, 400) + 0.5) * 10.0 ** -e for e in range(0, 18)]
    rounded = [np.array([round(x, int(k)) for x, k in zip(rng.uniform(-10, 10, 3000),
                                                            rng.integers(0, 14, 3000))])]
    special = [np.array([0.0, -0.0, np.inf, -np.inf, np.nan, -np.nan, 5e-324, -5e-324,
                         2.2250738585072014e-308, 1.7976931348623157e308, 1e22, 1e23, 1e-22,
                         1e-23, 0.1, 0.3, 1e-4, 9.9999999999995e-5, 1e12, 999999999999.5])]
    powers2 = [np.ldexp(1.0, rng.integers(-1074, 1023, 3000))]
    return np.concatenate(near + ties + rounded + special + powers2)


@pytest.mark.parametrize("precision", [1, 3, 6, 12, 13])
def test_g_fields_is_percent_formatting(precision):
    rng = np.random.default_rng(SEED + precision)
    v = np.concatenate([rng.uniform(-4, 4, 8000),
                        rng.normal(0, 1, 8000) * 10.0 ** rng.integers(-40, 40, 8000),
                        np.abs(rng.normal(0, 1, 5000)) * 10.0 ** rng.integers(-320, 300, 5000),
                        _hard_values(rng)])
    fmt = f"%.{precision}g"
    assert _texts(g_fields(v, precision)) == [fmt % x for x in v.tolist()]


def test_g_fields_refuses_a_precision_it_cannot_prove():
    with pytest.raises(ValueError):
        g_fields(np.ones(3), 14)


def test_join_rows_and_text_fields():
    q = np.array([[1.5, -0.0], [1e-17, 2.0]])
    cols = [g_fields(q[:, 0], 12), g_fields(q[:, 1], 12), text_fields(np.array(["a", "bcd"]))]
    assert join_rows(cols) == "1.5,-0,a\n1e-17,2,bcd\n"
    assert text_fields(np.array(["a\x00b"])) is None
    assert text_fields(np.array(["\u00e9"])) is None


needs_c = pytest.mark.skipif(c_reader() is None, reason="armplan.io._numtext (the optional C "
                             "reader) was not built here; numpy's loadtxt reads instead")


def _body(strings: list[str], ncols: int) -> str:
    return "".join(",".join(strings[i:i + ncols]) + "\n" for i in range(0, len(strings), ncols))


@needs_c
def test_parse_table_is_float_bit_for_bit():
    rng = np.random.default_rng(SEED)
    u = rng.uniform(-3, 3, 14000)
    w = rng.normal(0, 1, 14000) * 10.0 ** rng.integers(-40, 40, 14000)
    mids = []  # decimal midpoints between neighbouring doubles (ties to even) and near them
    for x in rng.uniform(0.1, 10, 700):
        a, b = Decimal(float(x)), Decimal(float(np.nextafter(x, 20)))
        m = str((a + b) / 2)
        mids += [m, m[:19], m + "1", m[:-1] + "9"]
    groups = {
        "17g": [f"{x:.17g}" for x in u], "repr": [repr(float(x)) for x in w],
        "12g": [f"{x:.12g}" for x in u], "e": [f"{x:.20e}" for x in w],
        "E+": [f"{x:+.5E}" for x in w], "fixed": [f"{x:.25f}" for x in u],
        "ints": [str(i) for i in rng.integers(-10 ** 18, 10 ** 18, 7000)],
        "long": ["1" * 30 + "." + "3" * 30, "0." + "0" * 30 + "7", "123456789012345678901",
                 "1e-400", "4.9406564584124654e-324", "2.2250738585072011e-308", "1e308",
                 "1.7976931348623157e308", "1.7976931348623158e308", "1e999", ".5", "5.",
                 "-.5", "+5", "0", "-0", "-0.0", "00001.5000", "1E-5", "1e+05", "0e0", "1.e3"],
        "mid": mids}
    for name, s in groups.items():
        n = len(s) - len(s) % 7 or len(s)
        ncols = 7 if len(s) >= 7 else 1
        s = s[:n] if ncols == 7 else s
        got = parse_table(_body(s, ncols), ncols)
        want = np.array([float(x) for x in s]).reshape(-1, ncols)
        assert got is not None, name
        assert np.array_equal(got.view(np.int64), want.view(np.int64)), name


@needs_c
def test_parse_table_reads_what_loadtxt_reads():
    rng = np.random.default_rng(SEED + 1)
    s = [f"{x:.17g}" for x in rng.normal(0, 1, 700) * 10.0 ** rng.integers(-30, 30, 700)]
    text = _body(s, 7)
    a = parse_table(text, 7)
    b = np.loadtxt(io.StringIO(text), delimiter=",", ndmin=2)
    assert np.array_equal(a.view(np.int64), b.view(np.int64))
    assert parse_table("1,2,3", 3).tolist() == [[1.0, 2.0, 3.0]]  # no final line break
    assert parse_table("1\n2\n", 1).tolist() == [[1.0], [2.0]]


@pytest.mark.parametrize("text", [
    "1,2\n3\n", "1,2,3\n4,5\n", "1,2\n3,4,5\n", "1,,2\n", "1,2,\n", ",1,2\n", "1,2,3\n\n4,5,6\n",
    "\n1,2,3\n", "1e,2,3\n", "1-2,3,4\n", "1.2.3,4,5\n", "e5,1,2\n", "1e5.3,1,2\n", "-,1,2\n",
    "1e+,1,2\n", ".,1,2\n", "nan,1,2\n", "inf,1,2\n", "1_0,1,2\n", "1 ,2,3\n", " 1,2,3\n",
    "1,2,3\r\n", "1,2,3\r", "0x10,1,2\n", "1,2,3\x00\n", "1,2,\u0663\n", "--1,2,3\n", "1e5e5,1,2\n",
    "", "\n"])
def test_parse_table_declines_anything_else(text):
    """Any other text is left to the caller's parser (None), which reads or refuses it."""
    assert parse_table(text, 3) is None
