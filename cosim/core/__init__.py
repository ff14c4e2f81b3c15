"""Level 0: errors, variables, the component contract, system, graph, experiment. Imports nothing above it."""
