"""An inverter-like DG as a pythonfmu (FMI 2.0 Co-Simulation) unit that meets the microgrid's
terminal contract (docs/feeders.md, "A DG of your own"): per unit on the system base S_base
at its terminals, machine quantities on its own rating S_rated (k = S_rated / S_base).

    measured frequency  w_f: 1/(s T_f + 1) of the voltage angle's rate, pu of f0
    power reference     P_ref = P_set + dFR - k w_f / n             (PFC droop n, own base)
    power response      dp/dt = (P_ref - p) / T_E                   (first order, exact per step)
    reactive power      q = Q0
    Norton source       I_N = conj((p + j q) / V) + j B_N V,  B_N = k B_f (a filter
                        capacitor B_f, pu on S_rated; G_N = 0)

V is the terminal voltage held over the step (the input set before the step), so the
outputs come from the unit's states only: it declares ``dependencies=""`` for each output,
as the contract asks (pythonfmu writes no dependencies by itself).  P_set = P0 - dFR(0), so
the unit starts in equilibrium at the power flow's P0, Q0, V0, theta0.
"""

import cmath
import math

from pythonfmu.fmi2slave import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class PyDG(Fmi2Slave):
    description = "inverter-like DG: droop, first-order power response, Norton source"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        par = {"causality": Fmi2Causality.parameter, "variability": Fmi2Variability.fixed}
        self.S_rated, self.S_base, self.f0 = 1.0, 10.0, 50.0
        self.P0, self.Q0, self.V0, self.theta0 = 0.05, 0.0, 1.0, 0.0
        self.T_E, self.n, self.T_f, self.B_f = 0.03, 0.1, 0.05, 0.05
        for name in ("S_rated", "S_base", "f0", "P0", "Q0", "V0", "theta0"):
            self.register_variable(Real(name, **par))
        for name in ("T_E", "n", "T_f", "B_f"):
            self.register_variable(Real(name, **par))
        self.G_N = self.B_N = 0.0
        for name in ("G_N", "B_N"):
            self.register_variable(
                Real(
                    name,
                    causality=Fmi2Causality.calculatedParameter,
                    variability=Fmi2Variability.fixed,
                )  # fmt: skip
            )
        self.V_re, self.V_im, self.dFR = 1.0, 0.0, 0.0
        for name in ("V_re", "V_im", "dFR"):
            self.register_variable(Real(name, causality=Fmi2Causality.input))
        self.I_re = self.I_im = self.P_IG = self.Q_IG = 0.0
        self.f_meas = 1.0
        for name in ("I_re", "I_im", "P_IG", "Q_IG", "f_meas"):
            self.register_variable(Real(name, causality=Fmi2Causality.output))
        self._p = self._w = self._theta = self._p_set = 0.0
        self._v = 1.0 + 0j

    def to_xml(self, model_options=None):
        root = super().to_xml(model_options or {})
        for unknown in root.iter("Unknown"):  # outputs from states only
            unknown.set("dependencies", "")
        return root

    def exit_initialization_mode(self):
        self.B_N = self.S_rated / self.S_base * self.B_f
        self._v = cmath.rect(self.V0, self.theta0)
        self._theta = self.theta0
        self._p, self._w = self.P0, 0.0
        self._p_set = self.P0 - self.dFR
        self._outputs()

    def _outputs(self):
        s = complex(self._p, self.Q0)
        i_n = (s / self._v).conjugate() + 1j * self.B_N * self._v
        self.I_re, self.I_im = i_n.real, i_n.imag
        self.P_IG, self.Q_IG, self.f_meas = self._p, self.Q0, 1.0 + self._w

    def do_step(self, current_time, step_size):
        v = complex(self.V_re, self.V_im)
        theta = cmath.phase(v)
        d = math.remainder(theta - self._theta, 2 * math.pi)
        self._theta = theta
        w_raw = d / (2 * math.pi * self.f0 * step_size)
        self._w = w_raw + (self._w - w_raw) * math.exp(-step_size / self.T_f)
        k = self.S_rated / self.S_base
        p_ref = self._p_set + self.dFR - k * self._w / self.n
        self._p = p_ref + (self._p - p_ref) * math.exp(-step_size / self.T_E)
        self._v = v
        self._outputs()
        return True
