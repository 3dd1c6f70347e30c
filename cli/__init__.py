"""armplan's command-line layer (installed as the package ``armplan_cli``).

It imports :mod:`armplan`; :mod:`armplan` never imports it.
"""
