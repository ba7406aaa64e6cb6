"""Lower layer, paper section III.E: wheel torques and steering angles from allocated forces.

- Torque (eq. 4): T_i = f_xi r + I_w domega_i/dt, with the wheel's angular acceleration
  implied by the planned vehicle acceleration, domega/dt = a_x / r (free rolling).
- Steering (eq. 35): delta_i = atan((v_y + x_i w) / (v_x - y_i w)) - alpha_i, with alpha_i
  from the inverse brush table ecu.tire.BrushTire.slip_angle_for(fy, fz_hat, mu, fx) (positive
  alpha gives negative Fy, so a leftward force asks for more steer than the geometric angle).
- Bump-steer feed-forward (eq. 37, "ff"): the road-wheel angle is actuator + bump, with the
  bump predicted from MEASURED jounce as cal.bump_steer_rad_per_m * susp_travel_m, so the
  actuator is commanded  geometric - alpha - bump.  The paper writes delta^t = ... + delta_s:
  its delta_s is the compensating angle, i.e. delta_s = -bump (it enlarges the command by
  what the suspension takes away, and reduces it by what the suspension adds).
- Compensation (eq. 24): u_i = (u_cmd - u_o) / (1 - exp(-dT/tau)) + u_o, applied per
  ``Options.compensation`` (by default with objective "jd" only, as the paper pairs them;
  "on" / "off" separate the two), and only for the dynamics the calibration declares
  (``Calibration.declare_actuators``): a zero time constant means no lag, gain 1, no
  compensation. Steering uses tau_steer. Torque mirrors the plant's split
  (docs/plant.md): the motor (tau_drive) drives and brakes down to -R,
  R = regen_limit min(1, |omega r| / regen_fade); the friction brake (tau_brake) takes only
  the part beyond -R. When the demand needs the friction brake, the command is -R plus the
  eq. (24) brake input, otherwise the eq. (24) motor input.
- Actuator state u_o: not the raw measurement but an observer of the declared actuator
  model (first-order lag, then the declared rate limit), driven by the commands that really
  left the limiter (``commit``) and corrected towards the measurement with gain
  ``actuator_observer_gain`` per period. Eq. (24) has a gain of 10.5 for the 100 ms steering
  lag (20 at the Nyquist frequency for the difference it takes): fed the measured angle it
  multiplies the measurement's quantisation and noise by 9.5 and its own period-2 echo into
  a 0.1-0.2 deg ripple (docs/control.md). The reachable target is clipped to the declared
  actuator rate over one period, and the command to the limiter's window around the last
  command, so the compensation never asks for what the limiter will refuse.
- Two-degree-of-freedom steering target (``compensation_steer_split_s``): eq. (24) leads
  only the target's low-passed part; the rest is handed on as the declared lag alone would
  follow it (``split_lead_target``). No delay to first order, and less of the one-period
  inverse's gain (up to 20) on what the target does from one period to the next.
  ``compensation_torque_split_s`` does the same for the torque targets (the lag of the
  motor, or beyond the motor's regenerative capacity the friction brake's).
- Reversals against the limiter (``compensation_steer_reversal_periods`` /
  ``compensation_torque_reversal_periods`` = N): a command that eq. (24) and the limiter's
  window turn back against its last step is held at the last command unless turning back
  brings the declared actuator model closer to the target, extrapolated at its own mean
  rate over the last N periods, over N periods of this layer's own rule
  (``*_horizon_cost``, ``keeps_direction``). Eq. (24) is the one-period inverse: N = 1 is
  the rule's absence. With ``compensation_*_reversal_quadratic`` = 1 the target is
  extrapolated instead along the least-squares quadratic through the last N + 1 targets
  (``aim_prediction``): a target that keeps its direction but slows down is predicted to
  slow down, not to run on, so the rule no longer turns back for it.
"""

from .compiled import Actuation
from .lag import compensate, compensation_gain, lag_factor
from .reference import (
    STATUS_ALPHA_ZEROED,
    STATUS_NONFINITE_COMMAND,
    ActuationReference,
    SlipAngleFn,
)

__all__ = [
    "STATUS_ALPHA_ZEROED",
    "STATUS_NONFINITE_COMMAND",
    "Actuation",
    "ActuationReference",
    "SlipAngleFn",
    "compensate",
    "compensation_gain",
    "lag_factor",
]
