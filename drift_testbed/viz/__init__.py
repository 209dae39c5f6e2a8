"""Figures (plots.py, matplotlib) and Rerun recordings (rerun/)."""


def pyplot():
    """matplotlib.pyplot on the Agg backend: figures are files, never windows, and Agg
    draws safely from worker threads. The import stays here, inside a function: it costs
    0.6-3 s on the shared 2-core machine (python -c 'import matplotlib.pyplot',
    measured), which a command that draws nothing (--no-plots, sweep workers,
    `list`) never pays."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt
