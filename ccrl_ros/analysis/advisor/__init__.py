"""The advisor-skill wing: an advisor's τ (and the other models' parameters) estimated from its
answers, with intervals and drift (:mod:`.advisor_fit`). It reads answers, not bags: the
recorded runs' advisor section, ``ccrl fit`` and the study use it. Imports only the sweep
wing (the paper's names of the advisor levels)."""
