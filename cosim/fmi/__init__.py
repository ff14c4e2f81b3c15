"""Level 1: FMI components (co-simulation, model exchange, isolation, mapping, archives, resolvers)."""
