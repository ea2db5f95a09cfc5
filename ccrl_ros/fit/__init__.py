"""Which rules did the paper run? The fit of the open rules to every published number (issue 14).

Layering: the fit runs the engine (:mod:`ccrl_ros.engine`) and scores with the analysis
(:mod:`ccrl_ros.analysis.sweeps.measures`), so it sits above both; neither imports it.

* :mod:`.claims`  the targets: the claims of :mod:`ccrl_ros.paper`, their cells, distances
* :mod:`.space`   the rule space: dimensions, options, rule sets
* :mod:`.evaluate` measuring a rule set with the engine (common random numbers)
* :mod:`.store`   the resumable store of measurements
* :mod:`.search`  the search (singles, pairs, triples, coordinate descent, confirmation)
* :mod:`.report`  the Markdown for docs/reproduction.md and docs/choices.md
* :mod:`.cli`     ``ccrl fit``
"""
