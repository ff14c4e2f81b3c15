"""Level 1: the co-simulation master (algorithm, step plan, execution, observers, manipulators). Knows only Component."""
