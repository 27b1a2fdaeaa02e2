"""Monte Carlo, tuning and the executor that spreads their runs."""
