"""The closed loop (loop.py), its logs (recorder.py), observers (observer.py), Ctrl-C
handling (interrupt.py) and the states archive (archive.py); the typed outcomes it
reports are drift_testbed.events (below controllers and tasks, which report them too)."""
