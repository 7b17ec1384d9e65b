"""``harness bench``: score inference methods on a fixed, versioned suite of error
scenarios, against the baselines and against a stored scorecard (regression mode)."""
