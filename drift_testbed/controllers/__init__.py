"""Controllers behind one seam (api.Controller), registered by name (registry.py).

- assisted.py: the paper's supervisor + RTI NMPC + by-wire mappings (`assisted`);
- passthrough.py: the driver alone, no assistance (`driver`);
- fixed_reference.py: the NMPC on fixed references from t = 0 (convergence runs);
- integrator.py: the integrator block between the velocity-form NMPC and the actuators.
The NMPC itself, the model and the supervisor logic live in the top-level `controller`
package.
"""

from drift_testbed.controllers.api import (
    MODE_CODES,
    Controller,
    ControlOutput,
    DriverInput,
    mode_of_code,
)
from drift_testbed.controllers.registry import (
    ControllerSpec,
    build_controller,
    controller_names,
    get_controller_spec,
)

__all__ = ["MODE_CODES", "ControlOutput", "Controller", "ControllerSpec", "DriverInput",
           "build_controller", "controller_names", "get_controller_spec", "mode_of_code"]
