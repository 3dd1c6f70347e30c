"""Numbers to and from text, vectorized, with exactly Python's results.

:func:`parse_table` reads a plain numeric CSV body with the C library's strtod (one call per
field from C, :mod:`armplan.io._numtext`; the values those of ``float``, bit for bit).

:func:`g_fields` formats float64 values as ``"%.{P}g" % v`` does (correctly rounded digits,
the same notation, trailing zeros and exponent form) with numpy integer arithmetic over whole
arrays; :func:`join_rows` lays such fields out as CSV lines. Values whose rounding cannot be
decided in double precision (within a few ulps of a decimal tie), or outside the range where
the powers of ten used are exact, are formatted by Python itself, so every byte is the same
as ``%`` formatting gives (proved against it on seeded random values, ties, powers of ten,
zeros, tiny, huge and non-finite values in tests/test_numtext.py).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from armplan.errors import ArgumentError

try:  # optional: built by pip install where a C compiler is
    from armplan.io import _numtext
except ImportError:
    _numtext = None

_POW10 = np.array([10.0 ** k for k in range(23)])
"""10^0 .. 10^22: exactly representable in float64 (5^22 < 2^53)."""

@lru_cache(maxsize=1)
def _digits4() -> np.ndarray:
    """The four ASCII digits of 0..9999 in one uint32 each (byte order as in memory); made on
    first use (not at import)."""
    d = np.arange(10000)[:, None] // np.array([1000, 100, 10, 1]) % 10 + ord("0")
    return d.astype(np.uint8).view(np.uint32).ravel()


_IPOW10 = np.array([10 ** k for k in range(19)], dtype=np.int64)

_ZERO, _DOT, _MINUS, _PLUS, _E = ord("0"), ord("."), ord("-"), ord("+"), ord("e")


def g_fields(v, precision: int) -> np.ndarray:
    """``"%.{precision}g" % x`` for every x of the float64 array ``v`` (M,), as an (M, W)
    uint8 array of ASCII bytes, the unused bytes 0 (drop them to get the text). 1 <=
    precision <= 13."""
    P = int(precision)
    if not 1 <= P <= 13:
        raise ArgumentError("precision must be 1..13")
    v = np.ascontiguousarray(v, dtype=np.float64).ravel()
    M = v.size
    if M == 0:
        return np.zeros((0, 1), np.uint8)
    neg = np.signbit(v)
    a = np.abs(v)
    fin = np.isfinite(a)
    pos = fin & (a > 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        X = np.floor(np.log10(np.where(pos, a, 1.0))).astype(np.int64)
    lo_n, hi_n = float(_IPOW10[P - 1]), float(_IPOW10[P])
    y = _scaled(a, (P - 1) - X)
    # X is the exponent of a itself when 10^(P-1) <= y < 10^P (y before rounding; near either
    # end a misjudged y gives the same digits after the carry below). log10 may be one off
    # near a power of ten: move X and scale again, for those values only.
    for _ in range(2):
        off = np.flatnonzero(pos & ((y >= hi_n) | (y < lo_n)))
        if off.size == 0:
            break
        X[off] += np.where(y[off] >= hi_n, 1, -1)
        y[off] = _scaled(a[off], (P - 1) - X[off])
    hard = ~fin | (pos & ((y >= hi_n) | (y < lo_n) | (np.abs((P - 1) - X) > 44)))
    # y carries one or two roundings (|y - exact| < 2 ulp(y)): the nearest integer of the
    # exact value is that of y unless y lies within 4 ulps of a half-integer (then Python
    # decides).
    with np.errstate(invalid="ignore"):
        hard |= pos & (np.abs((y - np.floor(y)) - 0.5) <= 4.0 * np.spacing(y))
    norm = pos & ~hard
    n = np.where(norm, np.rint(y), 0.0).astype(np.int64)
    carry = n >= int(hi_n)  # rounded up to 10^P: one more in the exponent
    if carry.any():
        n[carry] = int(lo_n)
        X[carry] += 1
    # Digits (P of them) as ASCII from a table of 4-digit groups (float arithmetic: n <
    # 10^13 and every quotient below is exact after floor).
    G = (P + 3) // 4
    digits4 = _digits4()
    rest = n.astype(np.float64)
    grp = np.empty((M, G), np.uint32)
    for j in range(G - 1, 0, -1):
        hi = np.floor(rest / 10000.0)
        grp[:, j] = digits4[(rest - hi * 10000.0).astype(np.intp)]
        rest = hi
    grp[:, 0] = digits4[rest.astype(np.intp)]
    dch = grp.view(np.uint8)[:, 4 * G - P:]
    fixed = (X >= -4) & (X < P)
    # The mantissa's trailing zeros are dropped (ndig: the digits kept, at least 1), in fixed
    # notation not those of the integer part.
    nf = n.astype(np.float64)
    ndig = np.full(M, P)
    t = np.flatnonzero(norm & (nf == np.floor(nf / 10.0) * 10.0))
    d = 1
    while t.size:
        ndig[t] = P - d
        nf_t = nf[t] / 10.0 ** d
        d += 1
        t = t[nf_t == np.floor(nf_t / 10.0) * 10.0]
    nkeep = np.where(fixed & (X >= 0), np.maximum(ndig, X + 1), ndig)
    # The point: after digit X (fixed, X >= 0) or digit 0 (exponential), when a fraction
    # remains; "0." and -X-1 zeros before the digits (fixed, X < 0).
    fx_pos = norm & fixed & (X >= 0)
    ex = norm & ~fixed
    ptj = np.where(fx_pos, X, 0)
    has_pt = (fx_pos & (ndig > X + 1)) | (ex & (ndig > 1))
    small = np.flatnonzero(norm & fixed & (X < 0))
    zero = np.flatnonzero(fin & (a == 0.0))
    h = np.flatnonzero(hard)
    fmt = f"%.{P}g"
    hard_text = [(fmt % float(v[i])).encode("ascii") for i in h.tolist()]
    # Layout, only the parts some value uses: sign | "0." and up to 3 zeros | d0 pt0 d1 pt1
    # ... dm ptm d(m+1) ... d(P-1) (m: the last digit a point follows) | e, sign, digits.
    c_pre = int(bool(np.any(neg & (norm | (fin & (a == 0.0))))))
    n_pre = 2 + int(np.max(-X[small] - 1)) if small.size else 0
    c_dig = c_pre + n_pre
    r_pt = np.flatnonzero(has_pt)
    m = int(np.max(ptj[r_pt])) if r_pt.size else -1
    r_ex = np.flatnonzero(ex)
    three = bool(r_ex.size and np.max(np.abs(X[r_ex])) >= 100)
    c_exp = c_dig + P + m + 1
    W = max([c_exp + (4 + three if r_ex.size else 0), 1] + [len(t) for t in hard_text])
    out = np.zeros((M, W), np.uint8)
    k2 = min(P, m + 1)  # digits 0 .. m every other column, then the rest side by side
    out[:, c_dig:c_dig + 2 * k2:2] = dch[:, :k2]
    out[:, c_dig + 2 * k2:c_exp] = dch[:, k2:]
    cut = np.flatnonzero(nkeep < P)
    if cut.size:
        keep = np.arange(P)[None, :] < nkeep[cut, None]
        cols = c_dig + np.arange(P) + np.minimum(np.arange(P), m + 1)
        out[cut[:, None], cols[None, :]] *= keep
    if c_pre:
        out[:, 0] = np.where(neg & norm, _MINUS, 0)
    out[r_pt, c_dig + 2 * ptj[r_pt] + 1] = _DOT
    if small.size:
        out[small, c_pre] = _ZERO
        out[small, c_pre + 1] = _DOT
        nzero = -X[small] - 1  # 0..3
        for c in range(n_pre - 2):
            out[small[nzero > c], c_pre + 2 + c] = _ZERO
    if r_ex.size:
        xe = X[r_ex]
        ax = np.abs(xe)
        out[r_ex, c_exp] = _E
        out[r_ex, c_exp + 1] = np.where(xe < 0, _MINUS, _PLUS)
        if three:
            out[r_ex, c_exp + 2] = np.where(ax >= 100, ax // 100 + _ZERO, 0)
        out[r_ex, c_exp + 2 + three] = (ax // 10) % 10 + _ZERO
        out[r_ex, c_exp + 3 + three] = ax % 10 + _ZERO
    if zero.size:  # "0" or "-0"
        out[zero] = 0
        if c_pre:
            out[zero, 0] = np.where(neg[zero], _MINUS, 0)
        out[zero, c_dig] = _ZERO
    for i, t in zip(h.tolist(), hard_text):
        out[i] = 0
        out[i, :len(t)] = np.frombuffer(t, np.uint8)
    return out


def _scaled(a: np.ndarray, k: np.ndarray) -> np.ndarray:
    """a * 10^k: one rounding for |k| <= 22 (10^|k| is exact), two for 22 < |k| <= 44 (two
    exact factors); |k| is clipped to 44, beyond which the caller lets Python format the
    value. Either way |y - exact| < 2 ulp(y)."""
    ak = np.minimum(np.abs(k), 44)
    p1 = _POW10[np.minimum(ak, 22)]
    p2 = _POW10[np.maximum(ak - 22, 0)]
    with np.errstate(over="ignore", under="ignore", invalid="ignore"):
        return np.where(k >= 0, (a * p1) * p2, (a / p1) / p2)


def text_fields(strings) -> np.ndarray | None:
    """ASCII strings (M,) as an (M, W) uint8 array, unused bytes 0; None if a string is not
    ASCII or holds a NUL byte (it cannot be laid out this way)."""
    s = np.asarray(strings, dtype=str)
    kinds = sorted(set(s.tolist()))
    if any("\x00" in x or not x.isascii() for x in kinds):
        return None
    w = max([len(x) for x in kinds] + [1])
    table = np.zeros((len(kinds), w), np.uint8)
    for i, x in enumerate(kinds):
        table[i, :len(x)] = np.frombuffer(x.encode("ascii"), np.uint8)
    if len(kinds) > 8:  # many different strings: numpy encodes them all
        return table[np.searchsorted(np.array(kinds, dtype=str), s)]
    idx = np.zeros(s.shape[0], np.intp)
    for i, x in enumerate(kinds[1:], start=1):
        idx[s == x] = i
    return table[idx]


def join_rows(columns: list[np.ndarray], sep: bytes = b",", end: bytes = b"\n") -> str:
    """CSV lines from per-column byte fields ((N, W_k) uint8 arrays from :func:`g_fields` /
    :func:`text_fields`, unused bytes 0): the fields of a row joined by ``sep``, each row
    ended by ``end`` (one byte each)."""
    if not columns:
        return ""
    N = columns[0].shape[0]
    A = np.empty((N, sum(c.shape[1] for c in columns) + len(columns)), np.uint8)
    o = 0
    for k, c in enumerate(columns):
        A[:, o:o + c.shape[1]] = c
        o += c.shape[1]
        A[:, o] = ord(sep) if k < len(columns) - 1 else ord(end)
        o += 1
    flat = A.ravel()
    # np.compress: boolean indexing took 6x as long on this pattern
    return np.compress(flat != 0, flat).tobytes().decode("ascii")


def c_reader():
    """The C reader (armplan/io/_numtext.c, strtod), or None where it was not built."""
    return _numtext


def parse_table(text: str, ncols: int) -> np.ndarray | None:
    """The numbers of a plain CSV body as an (N, ncols) float64 array, each value the one
    ``float(field)`` gives, bit for bit; None for any other text or where the C reader was
    not built (the caller's parser then reads or refuses the text).

    Plain: lines of exactly ``ncols`` fields separated by commas and ended by ``\\n`` (the
    last one may end without it), each field ``[+-](digits[.digits]|.digits)[(e|E)[+-]
    digits]``; no spaces, no empty line or field, no other line break. The C library's
    strtod reads each field (correctly rounded, as float() is): 5,050 lines of 7 fields of 17
    significant digits in ~4 ms, against ~14 ms for numpy's loadtxt and float()."""
    ext = c_reader()
    if ext is None or ncols < 1:
        return None
    raw = ext.parse_table(text, int(ncols))  # the str itself (ASCII only), not a copy
    if raw is None:
        return None
    return np.frombuffer(raw, np.float64).reshape(-1, ncols)
