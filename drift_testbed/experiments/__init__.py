"""Experiments built on the closed loop: drift runs (drift.py, Sec. IV-B), convergence
runs (convergence.py, Sec. IV-A), the cross-plant matrix (matrix.py) and the scorecard
(scorecard.py). A run's measures are drift_testbed.tasks.metrics, its folder
drift_testbed.run_folder."""
