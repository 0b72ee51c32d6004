"""
The drivetrain's dynamics: the RK4 right-hand side and the contacts' stick and slip.

:func:`stage_function` builds the right-hand side (motor electrics, input and wheel
sides, eq. 3 of the variator, stage powers of the energy accounts) for one plant's
parameters and options. :class:`ContactDynamics` is the contact-mode part of
:class:`~scvt_core.plant.Plant`: slip onset at the traction limit, the slip velocity,
re-stick (a plastic merge), the outputs reported from the right-hand side, and what a
change of pivot mode does to the drivetrain. Its methods work on the plant's own
attributes (set up by ``Plant._setup`` and ``Plant.reset``), which the right-hand side
reads on every call.

Equations: eq. 3 is :func:`scvt_core.model.shift_accelerations`, the spin loss
:mod:`scvt_core.spin_loss`, the twist :mod:`scvt_core.vehicle`; the traction limits
(:func:`scvt_core.model.traction_limit`) are the plant's, set up once.
"""
from __future__ import annotations

import math

from scvt_core import model, spin_loss, vehicle

from .options import PIVOT_MOVING, PIVOT_PIVOT, SLIP_INPUT, SLIP_NONE, SLIP_OUTPUT

__all__ = ['stage_function', 'ContactDynamics']

_wheel_speeds_to_twist = vehicle.wheel_speeds_to_twist


def stage_function(pl):
    """
    Build the right-hand side of the RK4 for the parameters and options of plant ``pl``.

    Its constants are bound as closure variables (the hot path: 4 calls per step; a closure
    reads them cheaper than the instance). The mode that is fixed during a step (engaged,
    frame, slip kind, HOLD, F_s, voltage) is read from the plant passed in (so a copy of a
    plant steps its own state). Returns ``derivs``:

        derivs(pl, i, w, th, thd, ww, want_outputs=False) ->
            (di, dw, dth, dthd, dww, P_el, |P_el|, P_copper, P_load, P_other)

    P_other = (P_friction, P_spin, P_slip, P_grade), or None where all four are 0 by
    configuration and mode (no losses, no grade, not slipping: the ideal case builds no
    tuple for them); with ``want_outputs`` also (T_m, T_c, T_out, F_i, F_o, cos th,
    sin th). dthd is then not evaluated (0.0): it depends on F_s, and Plant.step()
    evaluates it with the next step's command when it reuses these derivatives as its
    first stage.
    """
    m = pl.motor
    Kt, J, Ra, Kb, La = m.K_t, m.J, m.R_a, m.K_b, m.L_a
    k, G, TLmag, w_eps = pl._k, pl._G, pl._TLmag, pl._w_eps_load
    r_i, r_o, fric, spin, paper_forces = pl._r_i, pl._r_o, pl._friction, pl._spin, pl._paper_forces
    Iw_drive, Iw_pivot, Tgrade = pl._Iw_drive, pl._Iw_pivot, pl._Tgrade
    JIw_drive, JIw_pivot = J * Iw_drive, J * Iw_pivot
    neg_TLmag = -TLmag
    sp = pl._sp
    shift_c = pl._shift_c
    losses = bool(fric or spin)
    other = bool(losses or Tgrade)       # P_other needed whatever the slip state
    # (the constants of the branches the ideal, sticking case does not take: in tuples,
    # each closure variable costs every call)
    loss_c = (fric, spin, spin_loss.input_loss_torque_c,
              spin_loss.spin_constants(sp) if spin else None, pl._spin_form)
    # Stribeck friction of a slipping contact (eq. 4): N, 2 N, mu_k, mu_s - mu_k, V_str
    slip_c = (sp.normal_force, 2.0 * sp.normal_force, sp.slip_mu_kinetic,
              sp.mu_static - sp.slip_mu_kinetic, sp.slip_stribeck_velocity)
    accel = model.shift_accelerations
    tanh, cos, sin = math.tanh, math.cos, math.sin

    def derivs(pl, i, w, th, thd, ww, want_outputs=False):
        Tm = Kt * i
        if losses:
            fric, spin, loss_torque, spin_c, spin_form = loss_c
            Tf = fric * tanh(w) if fric else 0.0
            Ts = loss_torque(th, w, spin_c, spin_form) if spin else 0.0
            Tnet = Tm - Tf - Ts
        else:
            Tf = Ts = 0.0
            Tnet = Tm                # = Tm - 0.0 - 0.0, exactly
        engaged = pl._mode_engaged
        if pl._frame_pivot:
            Iw, JIw, TLg = Iw_pivot, JIw_pivot, 0.0
        else:
            Iw, JIw, TLg = Iw_drive, JIw_drive, Tgrade
        TLc = neg_TLmag * tanh(ww / w_eps)           # = -TLmag * tanh(ww / w_eps)
        TL = TLc + TLg
        ct = cos(th)
        st = sin(th)
        kap = k * st / ct
        n = kap / G
        slip_kind = pl._slip_kind
        P_slip = 0.0
        if not engaged:
            Tc = Tout = 0.0
            dw = Tnet / J
            dww = TL / Iw
        elif slip_kind == SLIP_NONE:
            dn = k / (ct * ct * G)
            nnI = n * n * Iw
            a = J + nnI
            kin = JIw * dn * thd * w
            Tc = (nnI * Tnet + n * kin - n * J * TL) / a
            Tout = (n * Iw * Tnet + kin - J * TL) / (G * a)
            dw = (Tnet - Tc) / J
            dww = n * dw + dn * thd * w
        else:
            N, N2, mu_k, dmu, v_str = slip_c
            if slip_kind == SLIP_OUTPUT:
                dv = r_o * (kap * w - G * ww)
                F = N2 * (mu_k + dmu * math.exp(-(dv / v_str) ** 2))
                F = math.copysign(F, dv if dv != 0.0 else pl._slip_sign)
                Tout = r_o * F
                Tc = kap * Tout
            else:
                dv = r_i * (w - (G * ww / kap if kap != 0.0 else 0.0))
                F = N * (mu_k + dmu * math.exp(-(dv / v_str) ** 2))
                F = math.copysign(F, dv if dv != 0.0 else pl._slip_sign)
                Tc = r_i * F
                Tout = Tc / kap if kap != 0.0 else 0.0
            P_slip = F * dv
            dw = (Tnet - Tc) / J
            dww = (G * Tout + TL) / Iw
        V = pl._V
        di = (V - Ra * i - Kb * w) / La
        # forces of eq. 3
        if paper_forces:
            Fi = Tnet / r_i
            Fo = (-TL / (G * r_o)) if engaged else 0.0
        else:
            Fi = Tc / r_i
            Fo = Tout / r_o
        vi = V * i
        P_other = (Tf * w, Ts * w, P_slip, -TLg * ww) if (other or slip_kind) else None
        if want_outputs:
            return (di, dw, 0.0 if pl._hold else thd, 0.0, dww, vi, abs(vi), Ra * i * i,
                    -TLc * ww, P_other, Tm, Tc, Tout, Fi, Fo, ct, st)
        if pl._hold:
            return (di, dw, 0.0, 0.0, dww, vi, abs(vi), Ra * i * i, -TLc * ww, P_other)
        return (di, dw, thd, accel(th, pl._Fs, Fi, Fo, shift_c, ct, st)[0], dww, vi, abs(vi),
                Ra * i * i, -TLc * ww, P_other)

    return derivs


class ContactDynamics:
    """
    Stick, slip and re-stick of the S-CVT contacts, for :class:`scvt_core.plant.Plant`.

    While the contacts stick, the wheel side follows the input through the ratio
    (n = tan(theta) (r_i/r_o) / G). A contact slips when it would carry more than its
    traction limit T_max = r mu_s N (:func:`scvt_core.model.traction_limit`; two output
    discs share T_out); it then transmits the Stribeck friction of eq. 4 and the two
    sides move separately, until the slip velocity crosses zero and they re-stick.
    """

    def _n(self, th):
        return self._k * math.tan(th) / self._G

    def _iw(self):
        return self._Iw_pivot if self._frame_pivot else self._Iw_drive

    def _slip_velocity(self, w, th, ww):
        """Slip velocity [m/s] of the slipping contact (input or output)."""
        kap = self._k * math.tan(th)
        if self._slip_kind == SLIP_INPUT:
            return self._r_i * (w - (self._G * ww / kap if kap else 0.0))
        return self._r_o * (kap * w - self._G * ww)

    def _start_slip(self, Tc, Tout):
        """
        Start the slip (slip onset) of the more loaded contact.

        ``Tc``, ``Tout``: the magnitudes of the torques the contacts would have to carry, one of
        them beyond its limit.
        """
        s = self.state
        self._slip_kind = (SLIP_INPUT if Tc / self._Tmax_in > Tout / self._Tmax_out
                           else SLIP_OUTPUT)
        # direction of the friction while the slip velocity is still zero: that of
        # the torque the sticking contact could not carry
        self._slip_sign = math.copysign(1.0, s.input_torque if self._slip_kind == SLIP_INPUT
                                        else s.output_torque)

    def _restick(self, w, th, ww, dv0):
        """
        Return (w, ww) after a slipping step that began at slip velocity ``dv0``.

        Merged (and the contacts sticking again) when the slip velocity crossed or reached 0.
        """
        dv1 = self._slip_velocity(w, th, ww)
        if dv1 == 0.0 or (dv0 > 0) != (dv1 > 0) or abs(dv1) < 1e-7:
            w, ww = self._merge(w, ww, th)
            self._slip_kind = SLIP_NONE
        return w, ww

    def _merge(self, w, ww, th):
        """Plastic re-stick: conserve (J w + n I_w ww) along the constraint."""
        J, Iw, n = self.motor.J, self._iw(), self._n(th)
        ke0 = 0.5 * J * w * w + 0.5 * Iw * ww * ww
        w1 = (J * w + n * Iw * ww) / (J + n * n * Iw)
        ww1 = n * w1
        ke1 = 0.5 * J * w1 * w1 + 0.5 * Iw * ww1 * ww1
        self.state.impact_loss += ke0 - ke1
        return w1, ww1

    def _pivot_engage(self, old_mode):
        """
        Update the drivetrain after the pivot switch reached the end stop of its mode.

        The mode is the state's pivot_mode (not MOVING); the switch came from ``old_mode``.
        """
        s = self.state
        new_frame = s.pivot_mode == PIVOT_PIVOT
        if new_frame != self._frame_pivot:
            # the wheel coordinate changes meaning: whatever motion is left is lost
            s.impact_loss += 0.5 * self._iw() * self._ww ** 2
            self._ww = 0.0
            self._frame_pivot = new_frame
        if old_mode == PIVOT_MOVING:
            # engaging: stick if the speeds match, else slip until they do
            n = self._n(s.variator_angle)
            if abs(n * s.motor_speed - self._ww) > 1e-6:
                self._slip_kind = SLIP_OUTPUT if self._slip_enabled else SLIP_NONE
                if not self._slip_enabled:
                    s.motor_speed, self._ww = self._merge(s.motor_speed, self._ww,
                                                          s.variator_angle)

    def _update_outputs(self, out):
        """
        Set the state's outputs from the right-hand side's ``out`` (want_outputs).

        From ``out`` and the wheel-side speed: torques, forces of eq. 3, wheel and output-shaft
        speeds, twist, slip flag, traction margin, kinetic and magnetic energy.
        """
        s = self.state
        s.armature_voltage = self._V
        s.motor_torque = out[10]
        s.input_torque = Tc = out[11]
        s.output_torque = Tout = out[12]
        s.input_force = out[13]
        s.output_force = out[14]
        ww = self._ww
        G = self._G
        # (sign_l * ww with sign_l = -1.0 in the pivot frame, +1.0 else: exact)
        if self._frame_pivot:
            wl, half_Iw = -ww, self._half_Iw_pivot            # = self._iw() / 2
        else:
            wl, half_Iw = ww, self._half_Iw_drive
        s.wheel_speed_right = ww
        s.wheel_speed_left = wl
        s.output_speed_right = G * ww
        s.output_speed_left = G * wl
        s.v, s.yaw_rate = _wheel_speeds_to_twist(wl, ww, self._vp)
        s.slip = slip = self._slip_kind != SLIP_NONE
        if s.pivot_mode != PIVOT_MOVING:     # = self._engaged()
            # 1 - |T|/T_max of the most loaded contact (model.traction_check's margin;
            # the two output discs share T_out, limits from model.traction_limit)
            m_in, m_out = abs(Tc) / self._Tmax_in, abs(Tout) / self._Tmax_out
            margin = 1.0 - (m_out if m_out > m_in else m_in)        # = max(m_in, m_out)
            # slipping: the contact carries only kinetic friction; report the margin < 0
            s.traction_margin = -abs(margin) if slip else margin
        else:
            s.traction_margin = 1.0
        s.kinetic_energy = self._half_J * s.motor_speed ** 2 + half_Iw * ww ** 2
        s.magnetic_energy = self._magnetic_energy(s.armature_current)
