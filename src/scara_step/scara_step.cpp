// scara_step: the plant's 1 ms tree step in one call (Plant._step_tree_fast, plant.py, in
// C++): classical RK4 (`step`) or the error-controlled Cash-Karp 5(4) pair (`adaptive`,
// integrator.ck45_second_order) on the constraint tree's (q, v) with
// pinocchio::constraintDynamics, joint friction and the torque clip, then the scalar
// singularity / assembly-mode test (ConstraintStepper.passes_check); with m > 0 also the
// dense output (integrator.hermite). The same operations in the same order as the Python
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
#include <limits>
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

// integrator.py: the Cash-Karp 5(4) tableau and the controller (the same double expressions)
namespace ck
{
constexpr double A21 = 1.0 / 5;
constexpr double A31 = 3.0 / 40, A32 = 9.0 / 40;
constexpr double A41 = 3.0 / 10, A42 = -9.0 / 10, A43 = 6.0 / 5;
constexpr double A51 = -11.0 / 54, A52 = 5.0 / 2, A53 = -70.0 / 27, A54 = 35.0 / 27;
constexpr double A61 = 1631.0 / 55296, A62 = 175.0 / 512, A63 = 575.0 / 13824,
                 A64 = 44275.0 / 110592, A65 = 253.0 / 4096;
constexpr double B1 = 37.0 / 378, B3 = 250.0 / 621, B4 = 125.0 / 594, B6 = 512.0 / 1771;
constexpr double E1 = 37.0 / 378 - 2825.0 / 27648;
constexpr double E3 = 250.0 / 621 - 18575.0 / 48384;
constexpr double E4 = 125.0 / 594 - 13525.0 / 55296;
constexpr double E5 = -277.0 / 14336;
constexpr double E6 = 512.0 / 1771 - 1.0 / 4;
constexpr double SAFETY = 0.9, FAC_MIN = 0.2, FAC_MAX = 5.0, MIN_STEP = 1e-10;
}  // namespace ck

// one accepted step for the dense output (integrator.Segment), actuated entries only
struct Segment
{
  double t0, h;
  std::array<double, 4> q0, v0, a0, q1, v1;
};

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
    for (Vec * x : {&a1_, &a2_, &a3_, &a4_, &a5_, &a6_, &v2_, &v3_, &v4_, &v5_, &v6_, &vn_, &qn_,
                    &qs_, &vs_, &s23_})
      x->resize(n);
  }

  int nv() const { return model_.nv; }

  // RK4: (x_next (8,), q, v, status, X): status 1 passed, 0 the check refuses the new q;
  // X (m-1, 8) the dense output (empty for m = 0)
  py::tuple step(const Arr & q_in, const Arr & v_in, std::array<double, 4> t, double h, int n,
                 int m, double dt)
  {
    const int nv = model_.nv;
    check_inputs(q_in, v_in, m);
    if (n < 1)
      throw py::value_error("n must be >= 1, got " + std::to_string(n));
    Arr q_out(nv), v_out(nv);
    Eigen::Map<Vec> q(q_out.mutable_data(), nv), v(v_out.mutable_data(), nv);
    q = Eigen::Map<const Vec>(q_in.data(), nv);
    v = Eigen::Map<const Vec>(v_in.data(), nv);
    set_torque(t);
    segs_.clear();
    const double h2 = 0.5 * h, h6 = h / 6.0, hh6 = h * h / 6.0;
    double ts = 0.0;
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
      Segment seg;
      if (m > 0)
        seg = segment(ts, h, q, v, a1_);
      q = q + h * v + hh6 * (a1_ + s23_);
      v = v + h6 * (a1_ + a4_ + 2.0 * s23_);
      if (m > 0)
      {
        ends(seg, q, v);
        segs_.push_back(seg);
        ts = ts + h;
      }
      vs_ = v;
      qs_ = q;
    }
    const int status = passes(q.data()) ? 1 : 0;
    return py::make_tuple(state(q, v), q_out, v_out, status, dense(q, v, dt, m));
  }

  // Cash-Karp 5(4) with step-size control over [0, dt] (integrator.ck45_second_order):
  // (x_next, q, v, status, accepted, rejected, evaluations, X); status 2: the step fell
  // below MIN_STEP dt (q, v then as they were)
  py::tuple adaptive(const Arr & q_in, const Arr & v_in, std::array<double, 4> tau, double dt,
                     double h_max, double tol_q, double tol_v, double band, double band_step,
                     int m)
  {
    using namespace ck;
    const int nv = model_.nv;
    check_inputs(q_in, v_in, m);
    Arr q_out(nv), v_out(nv);
    Eigen::Map<Vec> q(q_out.mutable_data(), nv), v(v_out.mutable_data(), nv);
    q = Eigen::Map<const Vec>(q_in.data(), nv);
    v = Eigen::Map<const Vec>(v_in.data(), nv);
    set_torque(tau);
    segs_.clear();
    double t = 0.0, h = std::min(h_max, dt), facmax = FAC_MAX;
    const double h_min = MIN_STEP * dt;
    int evals = 1, acc = 0, rej = 0;
    vs_ = v;
    qs_ = q;
    f(vs_, qs_, a1_);
    for (;;)
    {
      const double rem = dt - t;
      const bool last = h >= rem;
      if (last)
        h = rem;
      v2_ = v + h * (A21 * a1_);
      qs_ = q + h * (A21 * v);
      f(v2_, qs_, a2_);
      v3_ = v + h * (A31 * a1_ + A32 * a2_);
      qs_ = q + h * (A31 * v + A32 * v2_);
      f(v3_, qs_, a3_);
      v4_ = v + h * (A41 * a1_ + A42 * a2_ + A43 * a3_);
      qs_ = q + h * (A41 * v + A42 * v2_ + A43 * v3_);
      f(v4_, qs_, a4_);
      v5_ = v + h * (A51 * a1_ + A52 * a2_ + A53 * a3_ + A54 * a4_);
      qs_ = q + h * (A51 * v + A52 * v2_ + A53 * v3_ + A54 * v4_);
      f(v5_, qs_, a5_);
      v6_ = v + h * (A61 * a1_ + A62 * a2_ + A63 * a3_ + A64 * a4_ + A65 * a5_);
      qs_ = q + h * (A61 * v + A62 * v2_ + A63 * v3_ + A64 * v4_ + A65 * v5_);
      f(v6_, qs_, a6_);
      evals += 5;
      vn_ = v + h * (B1 * a1_ + B3 * a3_ + B4 * a4_ + B6 * a6_);
      qn_ = q + h * (B1 * v + B3 * v3_ + B4 * v4_ + B6 * v6_);
      double mq = 0.0, mv = 0.0, r = 0.0;
      for (int k = 0; k < 4; ++k)
      {
        const int i = it_[k];
        const double ev = h * (E1 * a1_[i] + E3 * a3_[i] + E4 * a4_[i] + E5 * a5_[i]
                               + E6 * a6_[i]);
        const double eq = h * (E1 * v[i] + E3 * v3_[i] + E4 * v4_[i] + E5 * v5_[i]
                               + E6 * v6_[i]);
        mq = (k == 0 || std::abs(eq) > mq) ? std::abs(eq) : mq;
        mv = (k == 0 || std::abs(ev) > mv) ? std::abs(ev) : mv;
      }
      const double err = std::max(mq / tol_q, mv / tol_v);
      double fac = err > 0.0 ? SAFETY * std::pow(err, -0.2) : FAC_MAX;
      if (band > 0.0)
      {
        for (int k = 0; k < 4; ++k)
        {
          const int i = it_[k];
          const double w[7] = {v[i], v2_[i], v3_[i], v4_[i], v5_[i], v6_[i], vn_[i]};
          double lo = w[0], hi = w[0];
          for (int j = 1; j < 7; ++j)
          {
            lo = w[j] < lo ? w[j] : lo;
            hi = w[j] > hi ? w[j] : hi;
          }
          if (lo < band && hi > -band)
          {
            const double d = (hi - lo) / band_step;
            r = d > r ? d : r;
          }
        }
        if (r > 0.0)
          fac = std::min(fac, SAFETY / r);
      }
      if (err <= 1.0 && r <= 1.0)
      {
        ++acc;
        Segment seg;
        if (m > 0)
          seg = segment(t, h, q, v, a1_);
        q = qn_;
        v = vn_;
        if (m > 0)
        {
          ends(seg, q, v);
          segs_.push_back(seg);
        }
        if (last)
          break;
        t = t + h;
        vs_ = v;
        qs_ = q;
        f(vs_, qs_, a1_);
        ++evals;
        h = std::min(h * std::min(facmax, std::max(FAC_MIN, fac)), h_max);
        facmax = FAC_MAX;
      }
      else
      {
        ++rej;
        h = h * std::min(1.0, std::max(FAC_MIN, fac));
        facmax = 1.0;
      }
      if (h < h_min)
        return py::make_tuple(state(q, v), q_out, v_out, 2, acc, rej, evals,
                              dense(q, v, dt, 0));
    }
    const int status = passes(q.data()) ? 1 : 0;
    py::array X = dense(q, v, dt, m);
    return py::make_tuple(state(q, v), q_out, v_out, status, acc, rej, evals + (m > 0), X);
  }

  bool passes_check(const Arr & q) const
  {
    if (q.ndim() != 1 || q.shape(0) != model_.nq)
      throw py::value_error("q must have shape (" + std::to_string(model_.nq) + ",)");
    return passes(q.data());
  }

private:
  void check_inputs(const Arr & q_in, const Arr & v_in, int m) const
  {
    const int nv = model_.nv;
    if (q_in.ndim() != 1 || q_in.shape(0) != nv || v_in.ndim() != 1 || v_in.shape(0) != nv)
      throw py::value_error("q and v must have shape (" + std::to_string(nv) + ",)");
    if (m < 0)
      throw py::value_error("m must be >= 0, got " + std::to_string(m));
  }

  // the clipped torque; without friction it goes into the tree torque once
  void set_torque(std::array<double, 4> t)
  {
    if (lim_ > 0.0)
      for (double & x : t)
        x = std::min(std::max(x, -lim_), lim_);
    t_ = t;
    friction_ = !(visc_ == 0.0 && coul_ == 0.0);
    if (!friction_)
      for (int k = 0; k < 4; ++k)
        tt_[it_[k]] = t[k];
  }

  // the acceleration: friction per stage, then constraintDynamics
  void f(const Vec & vv, const Vec & qq, Vec & a)
  {
    if (friction_)
      for (int k = 0; k < 4; ++k)
      {
        const double w = vv[it_[k]];
        tt_[it_[k]] = t_[k] - (visc_ * w + coul_ * std::tanh(w / v_s_));
      }
    a = pinocchio::constraintDynamics(model_, data_, qq, vv, tt_, cmodels_, cdatas_, prox_);
  }

  template<class Q, class V>
  Segment segment(double t0, double h, const Q & q, const V & v, const Vec & a) const
  {
    Segment s;
    s.t0 = t0;
    s.h = h;
    for (int k = 0; k < 4; ++k)
    {
      s.q0[k] = q[it_[k]];
      s.v0[k] = v[it_[k]];
      s.a0[k] = a[it_[k]];
    }
    return s;
  }

  template<class Q, class V>
  void ends(Segment & s, const Q & q, const V & v) const
  {
    for (int k = 0; k < 4; ++k)
    {
      s.q1[k] = q[it_[k]];
      s.v1[k] = v[it_[k]];
    }
  }

  template<class Q, class V>
  Arr state(const Q & q, const V & v) const
  {
    Arr out(8);
    double * o = out.mutable_data();
    for (int k = 0; k < 4; ++k)
    {
      o[k] = q[it_[k]];
      o[4 + k] = v[it_[k]];
    }
    return out;
  }

  // integrator.hermite: the quintic Hermite interpolant of each step at j dt / m; one more
  // evaluation for the acceleration at the interval end (m > 0)
  template<class Q, class V>
  py::array dense(const Q & q, const V & v, double dt, int m)
  {
    const py::ssize_t rows = m > 1 ? m - 1 : 0;
    Arr X(std::vector<py::ssize_t>{rows, 8});
    if (m < 1)
      return X;
    vs_ = v;
    qs_ = q;
    f(vs_, qs_, a1_);
    std::array<double, 4> a_end;
    for (int k = 0; k < 4; ++k)
      a_end[k] = a1_[it_[k]];
    double * o = X.mutable_data();
    std::size_t i = 0;
    const std::size_t ns = segs_.size();
    for (int j = 1; j < m; ++j)
    {
      const double tj = j * dt / m;
      while (i + 1 < ns && tj > segs_[i].t0 + segs_[i].h)
        ++i;
      const Segment & g = segs_[i];
      const std::array<double, 4> & a1 = i + 1 < ns ? segs_[i + 1].a0 : a_end;
      const double h = g.h, s = (tj - g.t0) / h;
      const double s2 = s * s, s3 = s2 * s, s4 = s3 * s, s5 = s4 * s;
      const double p1 = s - 6.0 * s3 + 8.0 * s4 - 3.0 * s5;
      const double p2 = 0.5 * (s2 - 3.0 * s3 + 3.0 * s4 - s5);
      const double p3 = 10.0 * s3 - 15.0 * s4 + 6.0 * s5;
      const double p4 = -4.0 * s3 + 7.0 * s4 - 3.0 * s5;
      const double p5 = 0.5 * (s3 - 2.0 * s4 + s5);
      const double d1 = 1.0 - 18.0 * s2 + 32.0 * s3 - 15.0 * s4;
      const double d2 = 0.5 * (2.0 * s - 9.0 * s2 + 12.0 * s3 - 5.0 * s4);
      const double d3 = 30.0 * s2 - 60.0 * s3 + 30.0 * s4;
      const double d4 = -12.0 * s2 + 28.0 * s3 - 15.0 * s4;
      const double d5 = 0.5 * (3.0 * s2 - 8.0 * s3 + 5.0 * s4);
      for (int k = 0; k < 4; ++k)
      {
        const double dq = g.q1[k] - g.q0[k];
        o[8 * (j - 1) + k] = g.q0[k] + p3 * dq + h * (p1 * g.v0[k] + p4 * g.v1[k])
                             + (h * h) * (p2 * g.a0[k] + p5 * a1[k]);
        o[8 * (j - 1) + 4 + k] = d3 * dq / h + (d1 * g.v0[k] + d4 * g.v1[k])
                                 + h * (d2 * g.a0[k] + d5 * a1[k]);
      }
    }
    return X;
  }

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
  std::array<double, 4> t_{};
  bool friction_ = true;
  Vec tt_, a1_, a2_, a3_, a4_, a5_, a6_, v2_, v3_, v4_, v5_, v6_, vn_, qn_, qs_, vs_, s23_;
  std::vector<Segment> segs_;
};

PYBIND11_MODULE(scara_step, m)
{
  m.doc() = "The plant's compiled 1 ms tree step (see plant.Plant._step_tree_fast).";
  m.attr("PINOCCHIO_VERSION") = PINOCCHIO_VERSION;
  m.attr("API_VERSION") = 2;  // plant.SCARA_STEP_API: 2 = adaptive step and dense output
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
         py::arg("n"), py::arg("m") = 0, py::arg("dt") = 0.0,
         "(x_next, q, v, status, X): n RK4 sub-steps of h (= dt / n); status 0 when the singularity / "
         "assembly-mode test refuses the new q, else 1; X (m-1, 8) the dense output")
    .def("adaptive", &TreeStep::adaptive, py::arg("q"), py::arg("v"), py::arg("tau"),
         py::arg("dt"), py::arg("h_max"), py::arg("tol_q"), py::arg("tol_v"), py::arg("band"),
         py::arg("band_step"), py::arg("m") = 0,
         "(x_next, q, v, status, accepted, rejected, evaluations, X): Cash-Karp 5(4) with "
         "error control over dt; status 2 when the step fell below 1e-10 dt")
    .def("passes_check", &TreeStep::passes_check, py::arg("q"));
}
