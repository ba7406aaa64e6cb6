"""The readable lower layer, plain Python: eq. (4) torques, the inverse tire, eq. (35)
targets with the eq. (37) feed-forward, the slip limiter and eq. (24) with its observer
(the package docstring says how). The oracle of the compiled ``Actuation``."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from dbc.types import Commands
from ecu.calibration import Calibration
from ecu.numeric import V_MIN_MPS, all_finite

from ._kernel import STATUS_ALPHA_ZEROED, STATUS_NONFINITE_COMMAND
from .lag import compensate, compensation_gain, lag_factor

__all__ = ["STATUS_ALPHA_ZEROED", "STATUS_NONFINITE_COMMAND", "ActuationReference",
           "SlipAngleFn"]

SlipAngleFn = Callable[[np.ndarray, np.ndarray, float, np.ndarray], np.ndarray]


def _default_slip_angle_fn(cal: Calibration) -> SlipAngleFn:
    """The inverse brush-model table of ecu.tire, bound to the calibration's stiffnesses."""
    from ecu.tire import BrushTire

    return BrushTire.from_calibration(cal).slip_angle_for


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else (hi if x > hi else x)


class ActuationReference:
    """Turns the allocated tire forces f (8,) into torque and actuator-angle commands.

    Readable, plain Python: the oracle of :class:`Actuation`, which compiles the per-period
    work (``step`` in one call, ``commit`` in another; the same arithmetic in the same
    order)."""

    def __init__(
        self,
        cal: Calibration,
        steering: str = "ff",
        compensate_dynamics: bool = True,
        slip_angle_fn: SlipAngleFn | None = None,
    ) -> None:
        self.cal = cal
        self.steering = steering
        self.compensate_dynamics = compensate_dynamics
        self.slip_angle_fn = slip_angle_fn or _default_slip_angle_fn(cal)
        self.x = [float(v) for v in cal.wheel_x_m]
        self.y = [float(v) for v in cal.wheel_y_m]
        self.bump = [float(v) for v in cal.bump_steer_rad_per_m]
        dT = cal.period_s
        self.gain_steer = compensation_gain(cal.tau_steer_s, dT, cal.compensation_steer_tau_s)
        self.gain_drive = compensation_gain(cal.tau_drive_s, dT, cal.compensation_torque_tau_s)
        self.gain_brake = compensation_gain(cal.tau_brake_s, dT, cal.compensation_torque_tau_s)
        self.lag_steer = lag_factor(cal.tau_steer_s, dT)
        self.lag_drive = lag_factor(cal.tau_drive_s, dT)
        self.lag_brake = lag_factor(cal.tau_brake_s, dT)
        # declared actuator rate per period (inf: none), and the limiter's (Table I)
        self.act_rate_steer = cal.actuator_steer_rate_rad_s * dT or math.inf
        self.act_rate_torque = cal.actuator_torque_rate_nm_s * dT or math.inf
        self.lim_rate_steer = cal.steer_rate_rad_per_period
        self.lim_rate_torque = cal.torque_rate_nm_per_period
        self.observer_gain = cal.actuator_observer_gain
        self.input_taps = max(1, int(cal.compensation_steer_taps))
        # two-degree-of-freedom split of the steering target (split_lead_target)
        self.split_steer = lag_factor(cal.compensation_steer_split_s, dT)
        self.torque_taps = max(1, int(cal.compensation_torque_taps))
        self.split_torque = lag_factor(cal.compensation_torque_split_s, dT)
        # horizons (periods) on which a command reversal is judged (keeps_direction)
        self.reversal_steer = max(0, int(cal.compensation_steer_reversal_periods))
        self.reversal_torque = max(0, int(cal.compensation_torque_reversal_periods))
        # the target those horizons see: at the mean rate, or along a quadratic
        self.quadratic_steer = bool(cal.compensation_steer_reversal_quadratic)
        self.quadratic_torque = bool(cal.compensation_torque_reversal_quadratic)
        # force the reversal rule does not turn the command back for (reversal_tolerances)
        self.reversal_force_n = float(cal.compensation_reversal_force_n)
        if not self.reversal_force_n >= 0.0:
            raise ValueError("compensation_reversal_force_n must be >= 0")
        self.ca_per_fz = float(cal.ca_per_fz)
        self.inverse_util_max = cal.inverse_util_max
        self.iw_over_r = cal.wheel_inertia_kgm2 / cal.wheel_radius_m
        # slip limiter: the slip ratios where the ECU's own (fitted brush) tire model is in
        # full sliding in pure slip, Cs |sigma_x| = 3 mu, sigma_x = kappa / (1 + kappa):
        # beyond them the model promises no more force, the real tire gives less
        sig = 3.0 * cal.mu_nominal / cal.cs_per_fz
        self.kappa_drive_max = sig / (1.0 - sig) if sig < 1.0 else math.inf
        self.kappa_brake_min = -sig / (1.0 + sig)
        self.slip_gain = cal.slip_control_gain_nm_s
        self.reset()

    def reset(self) -> None:
        """Forget the actuator model's state (the next step starts from the measurement)."""
        self._est_steer: list[float] | None = None
        self._est_torque: list[float] | None = None
        self._regen = [math.inf] * 4
        self._wheel_vx: list[float] | None = None
        self._hist_steer: list[list[float]] = []
        self._hist_torque: list[list[float]] = []
        self._split: list[list[float]] | None = None
        self._split_t: list[list[float]] | None = None
        # the targets eq. (24) aimed at (newest last) and the last committed command steps
        self._aims_s: list[list[float]] = []
        self._aims_t: list[list[float]] = []
        self._cmd_s: list[float] | None = None
        self._cmd_t: list[float] | None = None
        self._step_s = [0.0] * 4
        self._step_t = [0.0] * 4
        self._rev_tol_s = [0.0] * 4

    def _averaged(self, hist: list[list[float]], target: list[float], taps: int
                  ) -> list[float]:
        """Mean of the last ``compensation_steer_taps`` targets (this period's included).

        Eq. (24) is a lead filter: it multiplies what alternates from one period to the next
        in its input by 2 g - 1 (20 for the 100 ms steering lag). The moving average over
        two periods has a zero at that (Nyquist) frequency and half a period of delay.
        """
        if taps <= 1:
            return target
        hist.append(target)
        if len(hist) > taps:
            del hist[0]
        n = len(hist)
        return [sum(h[i] for h in hist) / n for i in range(4)]

    def split_lead_target(self, target: list[float]) -> list[float]:
        """The steering target eq. (24) is handed: the slow part of the target in full, the
        rest as the declared lag alone would follow it (two degrees of freedom).

        ``r_s = c r_s + (1 - c) r`` (c = exp(-dT / compensation_steer_split_s)) is
        compensated; the remainder ``r - r_s`` drives a model of the declared lag,
        ``q = a q + (1 - a) (r - r_s)`` (a = exp(-dT / tau_steer)), and eq. (24) aims at
        ``r_s + q``. From target to actuator this is L_s + L_a (1 - L_s) =
        (1 + (T_s + tau) s) / ((1 + T_s s)(1 + tau s)): unit gain and no delay to first order
        at low frequency (what is left is T_s tau times the target's acceleration), while the
        command's gain on target moves near the Nyquist frequency is cut (10 ms: 14.2 -> 8.9
        at 25 Hz, 20 -> 9.8 at 50 Hz; docs/control.md). c = 0: the target as it is.
        """
        c = self.split_steer
        if c <= 0.0:
            return target
        a = self.lag_steer
        st = self._split
        if st is None:  # [r_s, q] per wheel: start at the target, nothing left over
            st = [[target[i], 0.0] for i in range(4)]
            self._split = st
        out = [0.0] * 4
        for i in range(4):
            rs = c * st[i][0] + (1.0 - c) * target[i]
            q = a * st[i][1] + (1.0 - a) * (target[i] - rs)
            st[i][0], st[i][1] = rs, q
            out[i] = rs + q
        return out

    def split_torque_target(self, target: list[float], regen_nm: list[float]) -> list[float]:
        """``split_lead_target`` for the torque targets: the rest goes through the lag of
        the actuator that takes it, the motor's, or beyond the motor's regenerative
        capacity -R the friction brake's (c = exp(-dT / compensation_torque_split_s))."""
        c = self.split_torque
        if c <= 0.0:
            return target
        st = self._split_t
        if st is None:
            st = [[target[i], 0.0] for i in range(4)]
            self._split_t = st
        out = [0.0] * 4
        for i in range(4):
            a = self.lag_brake if target[i] < -regen_nm[i] else self.lag_drive
            rs = c * st[i][0] + (1.0 - c) * target[i]
            q = a * st[i][1] + (1.0 - a) * (target[i] - rs)
            st[i][0], st[i][1] = rs, q
            out[i] = rs + q
        return out

    @staticmethod
    def _push_aims(aims: list[list[float]], target: list[float], n: int) -> None:
        """Keep the last n + 1 targets eq. (24) aimed at (oldest first)."""
        aims.append(list(target))
        if len(aims) > n + 1:
            del aims[0]

    @staticmethod
    def aim_rate(aims: list[list[float]], i: int) -> float:
        """Wheel i's target rate per period over the held targets (0 with one)."""
        m = len(aims) - 1
        return (aims[-1][i] - aims[0][i]) / m if m > 0 else 0.0

    @staticmethod
    def aim_prediction(aims: list[list[float]], i: int, quadratic: bool
                       ) -> tuple[float, float, float]:
        """Wheel i's target now, its rate and its acceleration per period, from the held
        targets (oldest first): the newest and the mean rate (``aim_rate``), no
        acceleration; with ``quadratic`` and three or more targets, the least-squares
        quadratic through them evaluated at the newest (``t_j = t_0 + j v + j^2 a / 2``).

        The fit in orthogonal polynomials of z = k - (m - 1) / 2 (k = 0 .. m - 1, oldest
        first): 1, z and z^2 - S2 / m with S2 = sum z^2 are orthogonal on the symmetric
        points, so each coefficient is one projection, y ~ b0 + b1 z + b2 (z^2 - S2 / m).
        """
        m = len(aims)
        if not quadratic or m < 3:
            return aims[-1][i], ActuationReference.aim_rate(aims, i), 0.0
        c = 0.5 * (m - 1)
        s2 = 0.0
        sy0 = 0.0
        sy1 = 0.0
        for k in range(m):
            z = k - c
            y = aims[k][i]
            s2 = s2 + z * z
            sy0 = sy0 + y
            sy1 = sy1 + z * y
        q = s2 / m
        sp2 = 0.0
        sy2 = 0.0
        for k in range(m):
            z = k - c
            p2 = z * z - q
            sp2 = sp2 + p2 * p2
            sy2 = sy2 + p2 * aims[k][i]
        b0 = sy0 / m
        b1 = sy1 / s2
        b2 = sy2 / sp2
        return b0 + b1 * c + b2 * (c * c - q), b1 + 2.0 * b2 * c, 2.0 * b2

    def steer_policy(self, x: float, target: float, prev: float) -> float:
        """This layer's steering command from model state x: eq. (24) on the target
        clipped to the declared actuator rate, then the limiter's window around prev."""
        rs, ls = self.act_rate_steer, self.lim_rate_steer
        u = compensate(_clip(target, x - rs, x + rs), x, self.gain_steer)
        return _clip(u, prev - ls, prev + ls)

    def torque_policy(self, x: float, target: float, prev: float, regen_nm: float) -> float:
        """The same for the torque (motor + friction-brake split)."""
        rt, lt = self.act_rate_torque, self.lim_rate_torque
        u = self.compensate_torque(_clip(target, x - rt, x + rt), x, regen_nm)
        return _clip(u, prev - lt, prev + lt)

    def steer_horizon_cost(self, u0: float, x0: float, t0: float, v: float, n: int,
                           a: float = 0.0) -> float:
        """Sum of squared model errors over n periods: command u0 now, then this layer's
        own policy against the target extrapolated at rate v and acceleration a
        (t0 + j v + j^2 a / 2 in period j)."""
        x = self.predict_steer(x0, u0)
        e = x - t0
        cost = e * e
        prev = u0
        for j in range(1, n):
            t = t0 + j * v
            if a != 0.0:
                t = t + 0.5 * j * j * a
            u = self.steer_policy(x, t, prev)
            x = self.predict_steer(x, u)
            e = x - t
            cost = cost + e * e
            prev = u
        return cost

    def torque_horizon_cost(self, u0: float, x0: float, t0: float, v: float, n: int,
                            regen_nm: float, a: float = 0.0) -> float:
        """``steer_horizon_cost`` for a torque actuator (regenerative capacity held)."""
        x = self.predict_torque(x0, u0, regen_nm)
        e = x - t0
        cost = e * e
        prev = u0
        for j in range(1, n):
            t = t0 + j * v
            if a != 0.0:
                t = t + 0.5 * j * j * a
            u = self.torque_policy(x, t, prev, regen_nm)
            x = self.predict_torque(x, u, regen_nm)
            e = x - t
            cost = cost + e * e
            prev = u
        return cost

    @staticmethod
    def keeps_direction(u: float, prev: float, step: float, cost_turn: float,
                        cost_hold: float, margin: float = 0.0) -> bool:
        """Hold the last command instead of u when u turns the command back against its
        last step and turning back does not bring the declared actuator model closer to
        the target over the horizon (cost_turn, cost_hold: ``*_horizon_cost`` of u and of
        prev) by more than ``margin`` (n tol^2: the mean squared error over the n periods
        lowered by more than tol^2)."""
        return (u - prev) * step < 0.0 and not cost_turn + margin < cost_hold

    def reversal_tolerances(self, f: np.ndarray, fz_hat: np.ndarray, mu: float) -> None:
        """The reversal rule's steering tolerance per wheel: the angle that costs
        ``compensation_reversal_force_n`` of lateral force at this period's allocation.

        The tire's local cornering stiffness in the ECU's brush model, C = C_a Fz_hat
        (1 - u)^(2/3) (u = |f| / (mu Fz_hat), capped at ``inverse_util_max`` like the
        inverse; du/dg = 3 (1 - g)^2 = 3 (1 - u)^(2/3) of eq. 10), turns the force
        tolerance into tol = eps / C: a few thousandths of a degree on a loaded tire in
        its linear range, tenths of a degree on a saturated or a light one, where a
        steering error costs that little force. The torque's tolerance is eps r (the
        torque that gives eps at the road)."""
        eps = self.reversal_force_n
        if not eps > 0.0:
            self._rev_tol_s = [0.0] * 4
            return
        tol = []
        for i in range(4):
            z = max(float(fz_hat[i]), 1.0)
            u = math.hypot(float(f[2 * i]), float(f[2 * i + 1])) / (mu * z) if mu > 0.0 \
                else 0.0
            if not u < self.inverse_util_max:
                u = self.inverse_util_max
            tol.append(eps / (self.ca_per_fz * z * (1.0 - u) ** (2.0 / 3.0)))
        self._rev_tol_s = tol

    def wheel_torque(self, fx: np.ndarray, accel_x_mps2: float) -> list[float]:
        """Eq. (4): the torque that gives fx at the road while the wheel spins up with the car."""
        r = self.cal.wheel_radius_m
        spin = self.iw_over_r * accel_x_mps2
        return [float(fx[i]) * r + spin for i in range(4)]

    def slip_angles(self, f: np.ndarray, fz_hat: np.ndarray, mu: float) -> np.ndarray:
        """Inverse tire table: alpha_i for (fy_i, fz_hat_i) at the allocated fx_i.

        A force beyond ``inverse_util_max`` of mu Fz_hat is inverted at that utilisation
        (same direction): on the flat top of the tire curve the slip for a force grows
        without bound (brush: dg/du = 1 / (3 (1 - g)^2)), so the last per cent of force
        would be bought with up to a fifth of the sliding slip, and every small change of
        the allocation or of the load estimate near the limit would swing the steering.
        """
        fx, fy = f[0::2], f[1::2]
        cap = self.inverse_util_max * mu * np.maximum(fz_hat, 0.0)
        mag = np.hypot(fx, fy)
        over = mag > cap
        if over.any():
            k = np.where(over, cap / np.maximum(mag, 1e-12), 1.0)
            fx, fy = fx * k, fy * k
        return np.asarray(self.slip_angle_fn(fy, fz_hat, mu, fx), dtype=float)

    def geometric_angles(self, vx: float, vy: float, yaw_rate: float) -> list[float]:
        """First term of eq. (35): direction of each wheel centre's velocity."""
        v = vx if vx > V_MIN_MPS else V_MIN_MPS
        return [
            math.atan2(vy + self.x[i] * yaw_rate, v - self.y[i] * yaw_rate) for i in range(4)
        ]

    def steer_targets(
        self,
        alpha: np.ndarray,
        vx: float,
        vy: float,
        yaw_rate: float,
        travel_m: np.ndarray,
    ) -> tuple[list[float], list[float]]:
        """Road-wheel targets (eq. 35) and the actuator angles that realise them.

        "normal": actuator = road-wheel target (bump steer ignored).
        "ff": actuator = target - predicted bump steer (eq. 37).
        """
        geo = self.geometric_angles(vx, vy, yaw_rate)
        road = [geo[i] - float(alpha[i]) for i in range(4)]
        # speed of each wheel centre along the wheel's heading (for the slip limiter)
        self._wheel_vx = [
            math.hypot(vx - self.y[i] * yaw_rate, vy + self.x[i] * yaw_rate)
            * math.cos(float(alpha[i])) for i in range(4)
        ]
        if self.steering == "ff":
            act = [road[i] - self.bump[i] * float(travel_m[i]) for i in range(4)]
        else:
            act = list(road)
        return road, act

    def limit_slip(self, torque_nm: list[float], wheel_speed_rad_s: np.ndarray) -> list[float]:
        """Wheel-slip limiter on the eq. (4) torques: proportional, continuous, no window.

        A wheel whose slip ratio is past the tire model's full-sliding slip (spinning under
        drive, locking under braking) has its torque cut by ``slip_control_gain_nm_s`` x
        the wheel-speed excess, so it returns to the useful slip range over a few periods
        (gain I_w / (3 dT): three periods for the wheel's own dynamics). Zero correction
        inside the range, and continuous at its edges: no on/off intervention to cycle.
        """
        vxw = self._wheel_vx
        if vxw is None or self.slip_gain <= 0.0:
            return torque_nm
        r = self.cal.wheel_radius_m
        out = list(torque_nm)
        for i in range(4):
            v = vxw[i]
            if v < V_MIN_MPS:
                continue
            w = float(wheel_speed_rad_s[i])
            w_hi = v * (1.0 + self.kappa_drive_max) / r
            w_lo = v * (1.0 + self.kappa_brake_min) / r
            if w > w_hi and out[i] > 0.0:
                out[i] = max(0.0, out[i] - self.slip_gain * (w - w_hi))
            elif w < w_lo and out[i] < 0.0:
                out[i] = min(0.0, out[i] + self.slip_gain * (w_lo - w))
        return out

    def regen_capacity_nm(self, wheel_speed_rad_s: float) -> float:
        """Motor braking capacity R at this wheel speed (fades out at standstill)."""
        cal = self.cal
        surf = abs(wheel_speed_rad_s) * cal.wheel_radius_m
        fade = surf / cal.regen_fade_mps if cal.regen_fade_mps > 0.0 else 1.0
        return cal.regen_limit_nm * (fade if fade < 1.0 else 1.0)

    def compensate_torque(self, t_cmd: float, t_meas: float, regen_nm: float) -> float:
        """Eq. (24) for the motor + friction-brake pair (split as the plant splits it)."""
        motor_o = t_meas if t_meas > -regen_nm else -regen_nm
        brake_o = t_meas - motor_o
        if t_cmd < -regen_nm:  # friction brake needed: motor target -R, brake the rest
            return -regen_nm + compensate(t_cmd + regen_nm, brake_o, self.gain_brake)
        return compensate(t_cmd, motor_o, self.gain_drive)

    def predict_torque(self, t_o: float, t_cmd: float, regen_nm: float) -> float:
        """Declared torque actuator after one period at command t_cmd, from total t_o."""
        motor_o = t_o if t_o > -regen_nm else -regen_nm
        brake_o = t_o - motor_o
        motor_t = t_cmd if t_cmd > -regen_nm else -regen_nm
        brake_t = t_cmd - motor_t
        motor = motor_t + (motor_o - motor_t) * self.lag_drive
        brake = brake_t + (brake_o - brake_t) * self.lag_brake
        step = _clip(motor + brake - t_o, -self.act_rate_torque, self.act_rate_torque)
        return t_o + step

    def predict_steer(self, s_o: float, s_cmd: float) -> float:
        """Declared steering actuator after one period at command s_cmd, from angle s_o."""
        nxt = s_cmd + (s_o - s_cmd) * self.lag_steer
        return s_o + _clip(nxt - s_o, -self.act_rate_steer, self.act_rate_steer)

    def step(
        self,
        f: np.ndarray,
        accel_x_mps2: float,
        fz_hat: np.ndarray,
        mu: float,
        vx: float,
        vy: float,
        yaw_rate: float,
        travel_m: np.ndarray,
        torque_meas_nm: np.ndarray,
        steer_meas_rad: np.ndarray,
        wheel_speed_rad_s: np.ndarray | None = None,
        last_cmd: Commands | None = None,
    ) -> tuple[np.ndarray, np.ndarray, list[float], np.ndarray, int]:
        """One period of the lower layer from the allocated forces f (8,): eq. (4) torques
        at the planned acceleration, the inverse tire's slip angles (a non-finite one
        zeroed), the eq. (35) targets and eq. (24) commands.

        Returns (torque_nm, steer_rad, road-wheel targets, slip angles, status), status
        bit 0 (``STATUS_ALPHA_ZEROED``): a slip angle was non-finite and zeroed; bit 1
        (``STATUS_NONFINITE_COMMAND``): a command is non-finite (the caller holds its last).
        """
        torque = self.wheel_torque(f[0::2], accel_x_mps2)
        alpha = self.slip_angles(f, fz_hat, mu)
        self.reversal_tolerances(f, fz_hat, mu)
        status = 0
        if not all_finite(alpha.tolist()):
            status |= STATUS_ALPHA_ZEROED
            alpha = np.where(np.isfinite(alpha), alpha, 0.0)
        road, steer_act = self.steer_targets(alpha, vx, vy, yaw_rate, travel_m)
        tq, st = self.commands(torque, steer_act, torque_meas_nm, steer_meas_rad,
                               wheel_speed_rad_s, last_cmd)
        if not (all_finite(tq.tolist()) and all_finite(st.tolist())):
            status |= STATUS_NONFINITE_COMMAND
        return tq, st, road, alpha, status

    def window_steer_rad(self, steer_meas_rad: np.ndarray, last_cmd: Commands | None
                         ) -> np.ndarray:
        """The actuator angle the allocation's steering window (eqs. 32-34) is built on.

        The window says which road-wheel angles the next period can reach. Compensating a
        declared lag, that is where the actuator model is (the noise-free prediction that
        eq. 24 itself works from); without compensation the command goes to the actuator
        as it is and the limiter passes only its window around the last command, so the
        window is centred there (a lagging actuator's measured angle trails it by up to the
        lag times the steering rate, and a window on it offers angles the limiter refuses).
        """
        if self.compensate_dynamics and self._est_steer is not None:
            return np.array(self._est_steer)
        if not self.compensate_dynamics and last_cmd is not None and self.lag_steer > 0.0:
            return np.array(last_cmd.steer_rad, dtype=float)
        return np.asarray(steer_meas_rad, dtype=float)

    def _observe(self, est: list[float] | None, meas: np.ndarray, k: float) -> list[float]:
        """Actuator state estimate: the model's prediction pulled towards the measurement."""
        if est is None:
            return [float(v) for v in meas]
        return [est[i] + k * (float(meas[i]) - est[i]) for i in range(4)]

    def commands(
        self,
        torque_nm: list[float],
        steer_act_rad: list[float],
        torque_meas_nm: np.ndarray,
        steer_meas_rad: np.ndarray,
        wheel_speed_rad_s: np.ndarray | None = None,
        last_cmd: Commands | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Apply eq. (24) (when compensating) to the desired actuator outputs.

        The actuator state is the observer's estimate (see the module docstring); the
        reachable target is clipped to the declared actuator rate over one period and, with
        ``last_cmd`` (the limiter's current output), the command to the limiter's window
        around it.
        """
        if wheel_speed_rad_s is not None:
            torque_nm = self.limit_slip(list(torque_nm), wheel_speed_rad_s)
        if not self.compensate_dynamics:
            return np.array(torque_nm), np.array(steer_act_rad)
        ws = wheel_speed_rad_s if wheel_speed_rad_s is not None else np.full(4, 1e6)
        t_o = self._observe(self._est_torque, torque_meas_nm, self.observer_gain)
        s_o = self._observe(self._est_steer, steer_meas_rad, self.observer_gain)
        self._est_torque, self._est_steer = t_o, s_o
        rt, rs = self.act_rate_torque, self.act_rate_steer
        lt, ls = self.lim_rate_torque, self.lim_rate_steer
        if self.gain_steer > 1.0:  # only a lead filter needs its input's alternation removed
            steer_act_rad = self.split_lead_target([float(v) for v in steer_act_rad])
            steer_act_rad = self._averaged(self._hist_steer, [float(v) for v in steer_act_rad],
                                           self.input_taps)
        regens = [self.regen_capacity_nm(float(ws[i])) for i in range(4)]
        if self.gain_drive > 1.0 or self.gain_brake > 1.0:
            torque_nm = self.split_torque_target([float(v) for v in torque_nm], regens)
            torque_nm = self._averaged(self._hist_torque, [float(v) for v in torque_nm],
                                       self.torque_taps)
        nt, ns = self.reversal_torque, self.reversal_steer
        if nt > 0:
            self._push_aims(self._aims_t, [float(v) for v in torque_nm], nt)
        if ns > 0:
            self._push_aims(self._aims_s, [float(v) for v in steer_act_rad], ns)
        tq = [0.0] * 4
        st = [0.0] * 4
        for i in range(4):
            regen = regens[i]
            self._regen[i] = regen
            aim = float(torque_nm[i])
            target = _clip(aim, t_o[i] - rt, t_o[i] + rt)
            u = self.compensate_torque(target, t_o[i], regen)
            if last_cmd is not None:
                prev = float(last_cmd.torque_nm[i])
                u = _clip(u, prev - lt, prev + lt)
                if nt > 0 and (u - prev) * self._step_t[i] < 0.0:
                    t0, v, acc = self.aim_prediction(self._aims_t, i, self.quadratic_torque)
                    turn = self.torque_horizon_cost(u, t_o[i], t0, v, nt, regen, acc)
                    hold = self.torque_horizon_cost(prev, t_o[i], t0, v, nt, regen, acc)
                    tol = self.reversal_force_n * self.cal.wheel_radius_m
                    if self.keeps_direction(u, prev, self._step_t[i], turn, hold,
                                            nt * (tol * tol)):
                        u = prev
            tq[i] = u
            aim = float(steer_act_rad[i])
            target = _clip(aim, s_o[i] - rs, s_o[i] + rs)
            u = compensate(target, s_o[i], self.gain_steer)
            if last_cmd is not None:
                prev = float(last_cmd.steer_rad[i])
                u = _clip(u, prev - ls, prev + ls)
                if ns > 0 and (u - prev) * self._step_s[i] < 0.0:
                    t0, v, acc = self.aim_prediction(self._aims_s, i, self.quadratic_steer)
                    turn = self.steer_horizon_cost(u, s_o[i], t0, v, ns, acc)
                    hold = self.steer_horizon_cost(prev, s_o[i], t0, v, ns, acc)
                    tol = self._rev_tol_s[i]
                    if self.keeps_direction(u, prev, self._step_s[i], turn, hold,
                                            ns * (tol * tol)):
                        u = prev
            st[i] = u
        return np.array(tq), np.array(st)

    def commit(self, torque_nm: np.ndarray, steer_rad: np.ndarray) -> None:
        """The commands that left the limiter: advance the actuator model by one period."""
        tq = [float(v) for v in torque_nm]
        st = [float(v) for v in steer_rad]
        if self._cmd_t is not None and self._cmd_s is not None:
            self._step_t = [tq[i] - self._cmd_t[i] for i in range(4)]
            self._step_s = [st[i] - self._cmd_s[i] for i in range(4)]
        self._cmd_t, self._cmd_s = tq, st
        if self._est_torque is not None:
            self._est_torque = [
                self.predict_torque(self._est_torque[i], tq[i], self._regen[i]) for i in range(4)
            ]
        if self._est_steer is not None:
            self._est_steer = [self.predict_steer(self._est_steer[i], st[i]) for i in range(4)]
