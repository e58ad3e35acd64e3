"""The campaigns layer (``docs/architecture.md``): plan, executors, store, report and the loop
of a Monte Carlo campaign."""
