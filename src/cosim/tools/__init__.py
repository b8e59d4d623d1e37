"""Studies of one scenario: step-size convergence, timing, plots."""
