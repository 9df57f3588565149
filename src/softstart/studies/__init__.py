"""Studies built on the model and the optimiser: run, pareto."""
