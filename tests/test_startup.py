"""What the commands import (issue 17, item 3): modules a command does not need are not
imported, checked in a fresh interpreter (sys.modules after the command's imports)."""

from __future__ import annotations

import json
import subprocess
import sys

SCRIPT = r"""
import contextlib, io, json, sys
out = {}
from armplan_cli.main import main
with contextlib.redirect_stdout(io.StringIO()) as buf:
    rc = main(["schema"])
out["schema_rc"] = rc
out["schema_title"] = json.loads(buf.getvalue())["title"]
out["schema_pydantic"] = "pydantic" in sys.modules
import armplan.model.urdf
out["urdf_saxutils"] = "xml.sax.saxutils" in sys.modules
import armplan.timing.toppra_
import toppra.algorithm.algorithm as ta
out["toppra_matplotlib"] = "matplotlib" in sys.modules
from armplan.io.plots import pyplot
plt = pyplot()
fig, ax = plt.subplots(figsize=(1, 1))
out["figure"] = type(fig).__name__
out["toppra_plt_real"] = ta.plt.plot is sys.modules["matplotlib.pyplot"].plot
print(json.dumps(out))
"""


def test_light_imports():
    """armplan schema prints the shipped schema without pydantic; the URDF writer does not
    import xml.sax.saxutils (urllib, http, ssl); importing toppra through armplan imports
    neither matplotlib nor its pyplot, and pyplot still works afterwards (also toppra's
    name for it)."""
    r = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["schema_rc"] == 0 and out["schema_title"] == "armplan problem file"
    assert not out["schema_pydantic"]
    assert not out["urdf_saxutils"]
    assert not out["toppra_matplotlib"]
    assert out["figure"] == "Figure" and out["toppra_plt_real"]
