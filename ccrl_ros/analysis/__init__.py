"""Offline analysis, in four wings, each a sub-package that imports only the wings before it
(test/test_layering.py checks the order and that no modules import each other in a circle):

* :mod:`.sweeps`  sweep results: measures, statistics, tables, plots, reproduction, beyond
* :mod:`.advisor`  an advisor's skill estimated from its answers
* :mod:`.runs`  recorded runs (bags): episodes, integrity, audit, advisors, the report
* :mod:`.study`  a study with people: its folder, statistics, plots and page
"""
