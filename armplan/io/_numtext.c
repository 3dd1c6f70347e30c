/* Reading a plain numeric CSV body with the C library's strtod (armplan.io.numtext).
 *
 * parse_table(body: str, ncols: int) -> bytes | None
 *
 * The body is lines of exactly ncols fields separated by ',', each line ended by '\n' (the
 * last one may end without it), each field a plain decimal number:
 *     [+-] (digits [. digits*] | . digits) [(e|E) [+-] digits]
 * Nothing else: no spaces, no empty line or field, no other line break, no inf/nan, no
 * underscores. For such a body it returns the values as native float64 bytes, row by row;
 * for any other text None, and the caller's own parser reads the text (or refuses it with its
 * message). Every field of this grammar is read by strtod, which rounds correctly (IEEE
 * round-half-even from the exact decimal value), as Python's float() does: the same double,
 * bit for bit (tests/test_numtext.py compares them on millions of fields, near-midpoint
 * cases included). strtod follows LC_NUMERIC: where its decimal point is not '.', None.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <locale.h>
#include <stdlib.h>
#include <string.h>

/* Length of the number at s (up to end) if it matches the grammar, else 0. */
static Py_ssize_t number_length(const char *s, const char *end)
{
    const char *p = s;
    Py_ssize_t digits = 0;
    if (p < end && (*p == '+' || *p == '-'))
        p++;
    while (p < end && *p >= '0' && *p <= '9') {
        p++;
        digits++;
    }
    if (p < end && *p == '.') {
        p++;
        while (p < end && *p >= '0' && *p <= '9') {
            p++;
            digits++;
        }
    }
    if (digits == 0)
        return 0;
    if (p < end && (*p == 'e' || *p == 'E')) {
        Py_ssize_t ed = 0;
        p++;
        if (p < end && (*p == '+' || *p == '-'))
            p++;
        while (p < end && *p >= '0' && *p <= '9') {
            p++;
            ed++;
        }
        if (ed == 0)
            return 0;
    }
    return p - s;
}

static PyObject *parse_table(PyObject *self, PyObject *args)
{
    PyObject *text;
    Py_ssize_t ncols, size;
    if (!PyArg_ParseTuple(args, "Un", &text, &ncols))
        return NULL;
    const struct lconv *lc = localeconv();
    if (ncols < 1 || !PyUnicode_IS_ASCII(text) || !lc || strcmp(lc->decimal_point, ".") != 0)
        Py_RETURN_NONE;
    /* An ASCII str is its own UTF-8 text (no copy), ended by a NUL byte: strtod stops at it,
       or at the ',' or '\n' that ends each (checked) field. */
    const char *s = PyUnicode_AsUTF8AndSize(text, &size);
    if (!s)
        return NULL;
    if (size == 0)
        Py_RETURN_NONE;
    const char *end = s + size;
    /* Upper bound of the fields: one per separator, plus one. */
    Py_ssize_t cap = 1;
    for (const char *p = s; p < end; p++)
        cap += (*p == ',' || *p == '\n');
    /* The values go straight into the bytes object returned (cut to size at the end). */
    PyObject *res = PyBytes_FromStringAndSize(NULL, cap * (Py_ssize_t)sizeof(double));
    if (!res)
        return NULL;
    double *out = (double *)PyBytes_AS_STRING(res);
    Py_ssize_t n = 0, col = 0;
    int ok = 1;
    const char *p = s;
    while (p < end) {
        Py_ssize_t len = number_length(p, end);
        const char *q = p + len;
        if (len == 0) {
            ok = 0;
            break;
        }
        /* The field must end at a separator (or the end of the text). */
        if (q < end && *q != ',' && *q != '\n') {
            ok = 0;
            break;
        }
        char *e;
        out[n++] = strtod(p, &e);
        if (e != q) {
            ok = 0;
            break;
        }
        col++;
        if (q == end) {
            p = q;
            break;
        }
        if (*q == ',') {
            if (col >= ncols) { /* too many fields on this line */
                ok = 0;
                break;
            }
        } else { /* '\n' */
            if (col != ncols) {
                ok = 0;
                break;
            }
            col = 0;
        }
        p = q + 1;
    }
    /* The last line: complete, whether or not a '\n' ended it. */
    if (ok && !(col == ncols || (col == 0 && n > 0 && end[-1] == '\n')))
        ok = 0;
    if (!ok || n == 0) {
        Py_DECREF(res);
        Py_RETURN_NONE;
    }
    if (n < cap && _PyBytes_Resize(&res, n * (Py_ssize_t)sizeof(double)) < 0)
        return NULL;
    return res;
}

static PyMethodDef methods[] = {
    {"parse_table", parse_table, METH_VARARGS,
     "parse_table(body: str, ncols: int) -> bytes | None: the float64 values (native byte "
     "order) of a plain numeric CSV body, None for any other text (or a str not ASCII)."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_numtext",
                                    "strtod over a plain numeric CSV body.", -1, methods};

PyMODINIT_FUNC PyInit__numtext(void) { return PyModule_Create(&module); }
