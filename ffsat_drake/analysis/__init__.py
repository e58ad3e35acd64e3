"""The analysis layer (``docs/architecture.md``): metrics of a run, statistics, the paper's
conclusions, the figures, and the comparison of noise compensations."""
