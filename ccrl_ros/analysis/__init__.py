"""Measures, statistics, tables and plots of sweep results (paper III.E-G).

Everything here reads a sweep's ``sessions.parquet`` (and ``curves.npz`` for the learning
curves) and needs no ROS: :mod:`.measures` (SP, HS, AR, the Score of eq. 8), :mod:`.stats`
(ANOVA and Tukey's HSD, the "marked in gray" rule), :mod:`.tables` (``tables.md``, the
analogues of Tables I and II) and :mod:`.plots` (Figs. 1, 3, 4 and learning curves).
"""
