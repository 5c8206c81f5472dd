"""Safety: value-function backends (grid HJI, neural) and the least-restrictive safety filter."""
