"""Studies of many runs on the sweep engine (drift_testbed.sweep): the cross-plant
matrix (matrix.py), the population of simulated drivers (population.py) and the
scorecard (scorecard.py). One run is drift_testbed.runs."""
