"""Real-time factor of whole closed-loop scenarios (1 kHz MuJoCo plant + 100 Hz NMPC).

    python benchmarks/bench_closed_loop.py [SCENARIO ...]   (default: paper-drift)
"""

import sys

from drift_testbed.runs.drift import run_drift
from drift_testbed.scenario import load

if __name__ == "__main__":
    for name in sys.argv[1:] or ["paper-drift"]:
        m = run_drift(load(name)).metrics
        print(f"{name}: sim {m['sim_duration_s']:.1f} s, wall {m['wall_time_s']:.1f} s, "
              f"real-time factor {m['real_time_factor']:.1f}, RTI median "
              f"{m['nmpc']['solve_time_ms']['median']} ms", flush=True)
