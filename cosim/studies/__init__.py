"""Level 3: sweeps, metrics, plots and optimisation over scenarios."""
