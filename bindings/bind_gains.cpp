// Python bindings: Gains: constant and TBG.
#include "common.hpp"

namespace teamstack_py {

void bind_gains(nb::module_& m) {
  // ------------------------------------------------------------ gains
  nb::class_<Gain>(m, "Gain", "Task gain: ė* = −α(t) e.")
      .def_prop_ro("is_tbg", &Gain::is_tbg, "Whether the gain is a TBG (has a prescribed time tf).")
      .def("alpha", [](const Gain& g, nb::handle t) { return vectorize(t, [](const Gain& g, double t) { return g.alpha(t); }, g); },
           "t"_a, "α(t) [1/s]; t a float or an array [s].")
      .def("zeta", [](const Gain& g, nb::handle t) { return vectorize(t, [](const Gain& g, double t) { return g.zeta(t); }, g); },
           "t"_a, "Time base ζ(t) in [0, 1].")
      .def("zeta_dot", [](const Gain& g, nb::handle t) { return vectorize(t, [](const Gain& g, double t) { return g.zeta_dot(t); }, g); },
           "t"_a, "dζ/dt [1/s].")
      .def("error_ratio", [](const Gain& g, nb::handle t) { return vectorize(t, [](const Gain& g, double t) { return g.error_ratio(t); }, g); },
           "t"_a, "e(t)/e(t0) under ė = −α(t) e (closed form, eq. 29).")
      .def_prop_ro("residual_ratio", &Gain::residual_ratio, "e(tf)/e(t0) = e^{−α0 T} δ/(1+δ) (TBG; 0 for constant).")
      .def_prop_ro("peak_alpha", &Gain::peak_alpha, "Largest α(t) [1/s].")
      .def("shifted", &Gain::shifted, "dt"_a, "The same gain with its window moved by dt [s].");
  nb::class_<ConstantGain, Gain>(m, "Constant", "Constant gain alpha = α > 0 [1/s] (exponential convergence, eq. 5).")
      .def(nb::init<double>(), "alpha"_a)
      .def_prop_ro("value", [](const ConstantGain& g) { return g.alpha_constant(); }, "α [1/s].")
      .def("__repr__", [](const ConstantGain& g) { return "Constant(alpha=" + std::to_string(g.alpha_constant()) + ")"; });
  nb::class_<TBGGain, Gain>(m, "TBG",
                            "Terminal-attractor gain (eq. 19) converging at tf: α(t) = α0 + ζ̇/(1 − ζ + δ).\n\n"
                            "t0, tf: the window [s]; alpha0: α0 >= 0 [1/s]; delta: δ > 0, the residual e(tf)/e(t0) "
                            "= e^{−α0 T} δ/(1 + δ).")
      .def(nb::init<double, double, double, double>(), "t0"_a, "tf"_a, "alpha0"_a = defaults::alpha0, "delta"_a = defaults::delta)
      .def_prop_ro("t0", &Gain::t0, "Start of the window [s].")
      .def_prop_ro("tf", &Gain::tf, "Prescribed convergence time [s].")
      .def_prop_ro("alpha0", &Gain::alpha0, "Constant part α0 [1/s].")
      .def_prop_ro("delta", &Gain::delta, "δ: sets the residual at tf.")
      .def("__repr__", [](const TBGGain& g) {
        std::ostringstream s;
        s << "TBG(t0=" << g.t0() << ", tf=" << g.tf() << ", alpha0=" << g.alpha0() << ", delta=" << g.delta() << ")";
        return s.str();
      });
}

}  // namespace teamstack_py
