"""The OpenFOAM tier: case generation, execution and reading what the case sampled."""
