"""Studies: the layer above the engine and the analysis.

A study runs the engine (``ccrl_ros.engine``) and scores its results with the analysis
(``ccrl_ros.analysis``); neither of those imports this package. ``advisor_match`` finds the
collaboration that suits a recorded advisor; ``analyze`` is ``ccrl analyze`` with it.
"""
