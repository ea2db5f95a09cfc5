"""The sweep-results wing: measures, statistics, tables and plots of sweep results (paper
III.E-G), the reproduction report and the experiments beyond the paper.

Everything here reads a sweep's ``sessions.parquet`` (and ``curves.npz`` for the learning
curves) and needs no ROS: :mod:`.measures` (SP, HS, AR, the Score of eq. 8), :mod:`.stats`
(ANOVA and Tukey's HSD, the "marked in gray" rule), :mod:`.labels` (the names of methods,
advisor levels and parameters), :mod:`.tables` (``tables.md``, the analogues of Tables I and
II), :mod:`.plots` (Figs. 1, 3, 4 and learning curves), :mod:`.markdown`, :mod:`.beyond` and
:mod:`.reproduction`. The lowest wing of ``analysis``: it imports no other wing.
"""
