// scara_step: the plant's 1 ms tree step in one call (Plant._step_tree_fast, plant.py, in
// C++): classical RK4 on the constraint tree's (q, v) with pinocchio::constraintDynamics,
// joint friction and the torque clip, then the scalar singularity / assembly-mode test
// (ConstraintStepper.passes_check). The same operations in the same order as the Python
// step, which is its oracle in the tests. The pinocchio objects come from the Python ones
// (boost::python extract, the bindings' own converters), so model and constraints (with
// their Baumgarte gains) are those the Python step uses.
#include <pinocchio/fwd.hpp>

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

// the whole of boost/python: extract.hpp alone fails with the wheel's
// BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS (Boost 1.90)
#include <boost/python.hpp>

#include <pinocchio/algorithm/constrained-dynamics.hpp>

#include <array>
#include <cmath>
#include <string>
#include <vector>

namespace py = pybind11;
namespace bp = boost::python;

using Model = pinocchio::ModelTpl<double>;
using Data = pinocchio::DataTpl<double>;
using CModel = pinocchio::RigidConstraintModelTpl<double, 0>;
using CData = pinocchio::RigidConstraintDataTpl<double, 0>;
using Prox = pinocchio::ProximalSettingsTpl<double>;
using Vec = Eigen::VectorXd;
using Arr = py::array_t<double, py::array::c_style | py::array::forcecast>;

template<class T>
const T & from_python(py::handle obj, const char * what)
{
  bp::extract<T &> ex(obj.ptr());
  if (!ex.check())
    throw py::type_error(std::string(what) + " must be a pinocchio " + what + ", got "
                         + std::string(py::str(py::type::handle_of(obj).attr("__name__"))));
  return ex();
}

template<class T>
std::array<T, 4> four(const std::vector<T> & x, const char * what)
{
  if (x.size() != 4)
    throw py::value_error(std::string(what) + " must have 4 entries, got "
                          + std::to_string(x.size()));
  return {x[0], x[1], x[2], x[3]};
}

class TreeStep
{
public:
  TreeStep(py::handle model, py::sequence constraints, py::handle prox,
           const std::vector<int> & i_theta, const std::vector<int> & i_q1,
           const std::vector<int> & i_q2, const std::vector<double> & uw,
           const std::vector<double> & sigma, double max_cond, double viscous, double coulomb,
           double smoothing_velocity, double torque_limit)
  : model_(from_python<Model>(model, "Model")), data_(model_),
    prox_(from_python<Prox>(prox, "ProximalSettings")), it_(four(i_theta, "i_theta")),
    q1_(four(i_q1, "i_q1")), q2_(four(i_q2, "i_q2")), sigma_(four(sigma, "sigma")),
    limit_(1.0 / max_cond), visc_(viscous), coul_(coulomb), v_s_(smoothing_velocity),
    lim_(torque_limit)
  {
    for (py::handle c : constraints)
      cmodels_.push_back(from_python<CModel>(c, "RigidConstraintModel"));
    for (const CModel & c : cmodels_)
      cdatas_.emplace_back(c);
    if (uw.size() != 16)
      throw py::value_error("uw must have 16 entries, got " + std::to_string(uw.size()));
    for (int k = 0; k < 16; ++k)
      uw_[k] = uw[k];
    for (int k = 0; k < 4; ++k)
      for (int j : {it_[k], q1_[k], q2_[k]})
        if (j < 0 || j >= model_.nv || model_.nq != model_.nv)
          throw py::value_error("joint index " + std::to_string(j) + " outside the tree");
    pinocchio::initConstraintDynamics(model_, data_, cmodels_, cdatas_);
    const int n = model_.nv;
    tt_ = Vec::Zero(n);
    for (Vec * x : {&a1_, &a2_, &a3_, &a4_, &v2_, &v3_, &qs_, &vs_, &s23_})
      x->resize(n);
  }

  int nv() const { return model_.nv; }

  // (x_next (8,), q, v, passed): passed is False when the check refuses the new q
  py::tuple step(const Arr & q_in, const Arr & v_in, std::array<double, 4> t, double h, int n)
  {
    const int nv = model_.nv;
    if (q_in.ndim() != 1 || q_in.shape(0) != nv || v_in.ndim() != 1 || v_in.shape(0) != nv)
      throw py::value_error("q and v must have shape (" + std::to_string(nv) + ",)");
    if (n < 1)
      throw py::value_error("n must be >= 1, got " + std::to_string(n));
    Arr q_out(nv), v_out(nv);
    Eigen::Map<Vec> q(q_out.mutable_data(), nv), v(v_out.mutable_data(), nv);
    q = Eigen::Map<const Vec>(q_in.data(), nv);
    v = Eigen::Map<const Vec>(v_in.data(), nv);
    if (lim_ > 0.0)
      for (double & x : t)
        x = std::min(std::max(x, -lim_), lim_);
    const bool friction = !(visc_ == 0.0 && coul_ == 0.0);
    if (!friction)
      for (int k = 0; k < 4; ++k)
        tt_[it_[k]] = t[k];
    auto f = [&](const Vec & vv, const Vec & qq, Vec & a) {
      if (friction)
        for (int k = 0; k < 4; ++k)
        {
          const double w = vv[it_[k]];
          tt_[it_[k]] = t[k] - (visc_ * w + coul_ * std::tanh(w / v_s_));
        }
      a = pinocchio::constraintDynamics(model_, data_, qq, vv, tt_, cmodels_, cdatas_, prox_);
    };
    const double h2 = 0.5 * h, h6 = h / 6.0, hh6 = h * h / 6.0;
    vs_ = v;
    qs_ = q;
    for (int s = 0; s < n; ++s)
    {
      // vs_, qs_ hold v, q here (Map -> Vec: constraintDynamics takes plain vectors)
      f(vs_, qs_, a1_);
      v2_ = v + h2 * a1_;
      qs_ = q + h2 * v;
      f(v2_, qs_, a2_);
      v3_ = v + h2 * a2_;
      qs_ = q + h2 * v2_;
      f(v3_, qs_, a3_);
      vs_ = v + h * a3_;
      qs_ = q + h * v3_;
      f(vs_, qs_, a4_);
      s23_ = a2_ + a3_;
      q = q + h * v + hh6 * (a1_ + s23_);
      v = v + h6 * (a1_ + a4_ + 2.0 * s23_);
      vs_ = v;
      qs_ = q;
    }
    const bool ok = passes(q.data());
    Arr out(8);
    double * o = out.mutable_data();
    for (int k = 0; k < 4; ++k)
    {
      o[k] = q[it_[k]];
      o[4 + k] = v[it_[k]];
    }
    return py::make_tuple(out, q_out, v_out, ok);
  }

  bool passes_check(const Arr & q) const
  {
    if (q.ndim() != 1 || q.shape(0) != model_.nq)
      throw py::value_error("q must have shape (" + std::to_string(model_.nq) + ",)");
    return passes(q.data());
  }

private:
  // ConstraintStepper.passes_check, operation for operation
  bool passes(const double * qq) const
  {
    double r[4][4], serial = 0.0;
    for (int i = 0; i < 4; ++i)
    {
      const double th = qq[it_[i]], q1 = qq[q1_[i]], q2 = qq[q2_[i]];
      const double psi = th + q1;
      const double c2 = std::cos(q2);
      const double dz = c2 * std::sin(psi);
      if (dz > 0.0)
        return false;
      const double cp = c2 * std::cos(psi), s2 = std::sin(q2);
      const double ux = uw_[4 * i], uy = uw_[4 * i + 1], wx = uw_[4 * i + 2],
                   wy = uw_[4 * i + 3];
      r[i][0] = cp * ux + s2 * wx;
      r[i][1] = cp * uy + s2 * wy;
      r[i][2] = dz;
      r[i][3] = dz * sigma_[i];
      const double s = std::abs(std::sin(q1) * c2);
      serial = (i == 0 || s < serial) ? s : serial;
    }
    if (!(serial > limit_))
      return false;
    double prod = 1.0;
    for (auto & x : r)
      prod *= x[0] * x[0] + x[1] * x[1] + x[2] * x[2] + x[3] * x[3];
    return std::abs(det4(r)) / std::sqrt(prod) > limit_;
  }

  // stepper._det4 (Laplace expansion on 2x2 minors), the same terms in the same order
  static double det4(const double r[4][4])
  {
    const double a0 = r[0][0], a1 = r[0][1], a2 = r[0][2], a3 = r[0][3];
    const double b0 = r[1][0], b1 = r[1][1], b2 = r[1][2], b3 = r[1][3];
    const double c0 = r[2][0], c1 = r[2][1], c2 = r[2][2], c3 = r[2][3];
    const double d0 = r[3][0], d1 = r[3][1], d2 = r[3][2], d3 = r[3][3];
    const double s0 = a0 * b1 - a1 * b0, s1 = a0 * b2 - a2 * b0, s2 = a0 * b3 - a3 * b0;
    const double s3 = a1 * b2 - a2 * b1, s4 = a1 * b3 - a3 * b1, s5 = a2 * b3 - a3 * b2;
    const double m23 = c2 * d3 - c3 * d2, m13 = c1 * d3 - c3 * d1, m12 = c1 * d2 - c2 * d1;
    const double m03 = c0 * d3 - c3 * d0, m02 = c0 * d2 - c2 * d0, m01 = c0 * d1 - c1 * d0;
    return s0 * m23 - s1 * m13 + s2 * m12 + s3 * m03 - s4 * m02 + s5 * m01;
  }

  Model model_;
  Data data_;
  std::vector<CModel> cmodels_;
  std::vector<CData> cdatas_;
  Prox prox_;
  std::array<int, 4> it_, q1_, q2_;
  std::array<double, 4> sigma_;
  std::array<double, 16> uw_;
  double limit_, visc_, coul_, v_s_, lim_;
  Vec tt_, a1_, a2_, a3_, a4_, v2_, v3_, qs_, vs_, s23_;
};

PYBIND11_MODULE(scara_step, m)
{
  m.doc() = "The plant's compiled 1 ms tree step (see plant.Plant._step_tree_fast).";
  m.attr("PINOCCHIO_VERSION") = PINOCCHIO_VERSION;
  m.attr("EIGEN_VERSION") = std::to_string(EIGEN_WORLD_VERSION) + "."
                            + std::to_string(EIGEN_MAJOR_VERSION) + "."
                            + std::to_string(EIGEN_MINOR_VERSION);
  py::class_<TreeStep>(m, "TreeStep")
    .def(py::init<py::handle, py::sequence, py::handle, const std::vector<int> &,
                  const std::vector<int> &, const std::vector<int> &,
                  const std::vector<double> &, const std::vector<double> &, double, double,
                  double, double, double>(),
         py::arg("model"), py::arg("constraints"), py::arg("prox"), py::arg("i_theta"),
         py::arg("i_q1"), py::arg("i_q2"), py::arg("uw"), py::arg("sigma"),
         py::arg("max_cond"), py::arg("viscous"), py::arg("coulomb"),
         py::arg("smoothing_velocity"), py::arg("torque_limit"))
    .def_property_readonly("nv", &TreeStep::nv)
    .def("step", &TreeStep::step, py::arg("q"), py::arg("v"), py::arg("tau"), py::arg("h"),
         py::arg("n"),
         "(x_next, q, v, passed): n RK4 sub-steps of h; passed is False when "
         "the singularity / assembly-mode test refuses the new q")
    .def("passes_check", &TreeStep::passes_check, py::arg("q"));
}
