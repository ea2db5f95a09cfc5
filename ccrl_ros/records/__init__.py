"""The variation points of the algorithm, one record per variant, at layer 0 (below the core,
which runs them; config reads their names and fields): ``methods`` (``Method``: autonomous,
CCRL, IA, combined and the baselines) and ``advisor_models`` (``AdvisorModel``: softmax,
reliable, degrading, adversarial). docs/architecture.md's "How to add" lists say which files
a new one takes."""
