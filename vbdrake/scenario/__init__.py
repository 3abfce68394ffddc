"""Scenarios: robot x scene x perception x tasks (:mod:`~vbdrake.scenario.schema`), loaded with
their ``--set`` overrides (:mod:`~vbdrake.scenario.load`) and built into one Drake diagram
(:mod:`~vbdrake.scenario.build`, :mod:`~vbdrake.scenario.components`). The run and its files
are :mod:`vbdrake.scenarios`."""
