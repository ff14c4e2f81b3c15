"""Level 2: scenario formats (TOML, SSP), FMU export and the system diagram."""
