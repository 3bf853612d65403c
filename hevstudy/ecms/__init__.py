"""ECMS: an equivalent-consumption minimisation controller simulated forward, causally, on the
method-neutral model (``powertrain.problem.Problem``); docs/ecms.md."""
