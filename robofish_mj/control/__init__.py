"""Control layer: reaching-law controller, guidance, paths, metrics, autopilot, filters, the speed map
and the tracking configurations.

NumPy only (no mujoco import), so the MuJoCo tasks and the analytic model share
it (ARCHITECTURE.md). Frame: earth NED, SI units, angles in rad.
"""

from .autopilot import CHANNELS, Autopilot, AutopilotConfig, Command, Measurement, References
from .filters import BEAT_WINDOW, AttitudeFilter
from .guidance import GuidanceReference, guidance, tangent_angles, wrap_angle
from .metrics import overshoot, peak_deviation, rmse, rmse_3d, settling_time, steady_state_error
from .paths import PATHS, Heading, Path, from_callable, from_csv, from_samples, get_path, p1, p2
from .rlc import ReachingLawController, RLCGains, RLCState, rlc_initial_state, rlc_step
from .speed_map import speed_to_drive
from .tracking import GUIDANCES, guidance_config, track_config

__all__ = [
    "CHANNELS",
    "Autopilot",
    "AutopilotConfig",
    "Command",
    "Measurement",
    "References",
    "BEAT_WINDOW",
    "AttitudeFilter",
    "GuidanceReference",
    "guidance",
    "tangent_angles",
    "wrap_angle",
    "overshoot",
    "peak_deviation",
    "rmse",
    "rmse_3d",
    "settling_time",
    "steady_state_error",
    "PATHS",
    "Heading",
    "Path",
    "from_callable",
    "from_csv",
    "from_samples",
    "get_path",
    "p1",
    "p2",
    "ReachingLawController",
    "RLCGains",
    "RLCState",
    "rlc_initial_state",
    "rlc_step",
    "speed_to_drive",
    "GUIDANCES",
    "guidance_config",
    "track_config",
]
