"""The regression gate: result metrics against a committed baseline and relation rules."""
