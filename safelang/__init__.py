"""safelang: robot safety constraints from natural language, enforced by an online-updated HJ safety filter."""
