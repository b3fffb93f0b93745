// Native timing: Pinocchio's algorithms against optarm's generated C, same robot, same inputs.
//
// Built and run by benchmarks/native_vs_pinocchio.py, which generates "opt.c"/"opt.h" for the
// robot first. Usage: bench URDF EE_FRAME LOCKED_JOINTS(comma list or -) CALLS REPEATS
// Prints one line per function: name pinocchio_ns optarm_ns max_abs_difference
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/model.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/parsers/urdf.hpp>

#include "opt.h"

namespace pin = pinocchio;
using Clock = std::chrono::steady_clock;

// One generated function with its work arrays, allocated once.
struct Generated {
  int (*f)(const casadi_real **, casadi_real **, casadi_int *, casadi_real *, int);
  std::vector<const casadi_real *> arg;
  std::vector<casadi_real *> res;
  std::vector<casadi_int> iw;
  std::vector<casadi_real> w;
  Generated(int (*fn)(const casadi_real **, casadi_real **, casadi_int *, casadi_real *, int),
            int (*work)(casadi_int *, casadi_int *, casadi_int *, casadi_int *))
      : f(fn) {
    casadi_int sz_arg, sz_res, sz_iw, sz_w;
    work(&sz_arg, &sz_res, &sz_iw, &sz_w);
    arg.resize(sz_arg);
    res.resize(sz_res);
    iw.resize(sz_iw + 1);
    w.resize(sz_w + 1);
  }
  void operator()() { f(arg.data(), res.data(), iw.data(), w.data(), 0); }
};

template <class F>
double best_ns(F &&body, int calls, int repeats) {
  double best = std::numeric_limits<double>::infinity();
  for (int r = 0; r < repeats; ++r) {
    auto start = Clock::now();
    for (int i = 0; i < calls; ++i) body(i);
    double ns = std::chrono::duration<double, std::nano>(Clock::now() - start).count() / calls;
    best = std::min(best, ns);
  }
  return best;
}

int main(int argc, char **argv) {
  if (argc < 6) {
    std::fprintf(stderr, "usage: bench URDF EE_FRAME LOCKED CALLS REPEATS\n");
    return 2;
  }
  pin::Model full;
  pin::urdf::buildModel(argv[1], full);
  std::vector<pin::JointIndex> locked;
  std::stringstream names(argv[3]);
  for (std::string name; std::getline(names, name, ',');)
    if (name != "-") locked.push_back(full.getJointId(name));
  pin::Model model = locked.empty() ? full
                                    : pin::buildReducedModel(full, locked, pin::neutral(full));
  pin::Data data(model);
  const auto fid = model.getFrameId(argv[2]);
  const int calls = std::atoi(argv[4]), repeats = std::atoi(argv[5]);
  const int nv = model.nv;

  std::srand(0);
  std::vector<Eigen::VectorXd> qs, vs, as;
  for (int i = 0; i < calls; ++i) {
    qs.push_back(pin::randomConfiguration(model));
    vs.push_back(Eigen::VectorXd::Random(nv));
    as.push_back(Eigen::VectorXd::Random(nv));
  }
  Eigen::VectorXd g(3), zero6 = Eigen::VectorXd::Zero(6), out(nv), tau(nv);
  g << 0, 0, -9.81;
  Eigen::Matrix4d T;
  Eigen::MatrixXd J(6, nv), Jp = Eigen::MatrixXd::Zero(6, nv), M(nv, nv);
  volatile double sink = 0;

  Generated fk(opt_fk, opt_fk_work), jac(opt_jacobian, opt_jacobian_work),
      rnea(opt_rnea, opt_rnea_work), mass(opt_mass_matrix, opt_mass_matrix_work),
      fd(opt_forward_dynamics, opt_forward_dynamics_work);

  // Same numbers? (largest difference over all inputs, printed with each line)
  double d_fk = 0, d_jac = 0, d_rnea = 0, d_mass = 0, d_fd = 0;
  for (int i = 0; i < calls; ++i) {
    const auto &q = qs[i], &v = vs[i], &a = as[i];
    fk.arg[0] = q.data(); fk.res[0] = T.data(); fk();
    pin::forwardKinematics(model, data, q);
    pin::updateFramePlacement(model, data, fid);
    d_fk = std::max(d_fk, (data.oMf[fid].toHomogeneousMatrix() - T).cwiseAbs().maxCoeff());
    jac.arg[0] = q.data(); jac.res[0] = J.data(); jac();
    Jp.setZero();
    pin::computeFrameJacobian(model, data, q, fid, pin::LOCAL_WORLD_ALIGNED, Jp);
    d_jac = std::max(d_jac, (Jp - J).cwiseAbs().maxCoeff());
    rnea.arg = {q.data(), v.data(), a.data(), g.data(), zero6.data()}; rnea.res[0] = out.data();
    rnea();
    d_rnea = std::max(d_rnea, (pin::rnea(model, data, q, v, a) - out).cwiseAbs().maxCoeff());
    mass.arg[0] = q.data(); mass.res[0] = M.data(); mass();
    pin::crba(model, data, q);
    data.M.triangularView<Eigen::StrictlyLower>() = data.M.transpose().triangularView<Eigen::StrictlyLower>();
    d_mass = std::max(d_mass, (data.M - M).cwiseAbs().maxCoeff());
    tau = pin::rnea(model, data, q, v, a);
    fd.arg = {q.data(), v.data(), tau.data()}; fd.res[0] = out.data(); fd();
    d_fd = std::max(d_fd, (pin::aba(model, data, q, v, tau) - out).cwiseAbs().maxCoeff());
  }

  auto line = [](const char *name, double p, double o, double d) {
    std::printf("%s %.2f %.2f %.3e\n", name, p, o, d);
  };
  double p, o;
  p = best_ns([&](int i) {
    pin::forwardKinematics(model, data, qs[i]);
    sink = sink + pin::updateFramePlacement(model, data, fid).translation()[0];
  }, calls, repeats);
  o = best_ns([&](int i) { fk.arg[0] = qs[i].data(); fk(); sink = sink + T(0, 3); }, calls, repeats);
  line("fk", p, o, d_fk);
  p = best_ns([&](int i) {
    pin::computeFrameJacobian(model, data, qs[i], fid, pin::LOCAL_WORLD_ALIGNED, Jp);
    sink = sink + Jp(0, 0);
  }, calls, repeats);
  o = best_ns([&](int i) { jac.arg[0] = qs[i].data(); jac(); sink = sink + J(0, 0); }, calls, repeats);
  line("jacobian", p, o, d_jac);
  p = best_ns([&](int i) { sink = sink + pin::rnea(model, data, qs[i], vs[i], as[i])[0]; },
              calls, repeats);
  rnea.res[0] = out.data();
  o = best_ns([&](int i) {
    rnea.arg[0] = qs[i].data(); rnea.arg[1] = vs[i].data(); rnea.arg[2] = as[i].data();
    rnea(); sink = sink + out[0];
  }, calls, repeats);
  line("rnea", p, o, d_rnea);
  p = best_ns([&](int i) { sink = sink + pin::crba(model, data, qs[i])(0, 0); }, calls, repeats);
  o = best_ns([&](int i) { mass.arg[0] = qs[i].data(); mass(); sink = sink + M(0, 0); },
              calls, repeats);
  line("mass_matrix", p, o, d_mass);
  p = best_ns([&](int i) { sink = sink + pin::aba(model, data, qs[i], vs[i], as[i])[0]; },
              calls, repeats);
  o = best_ns([&](int i) {
    fd.arg[0] = qs[i].data(); fd.arg[1] = vs[i].data(); fd.arg[2] = as[i].data();
    fd(); sink = sink + out[0];
  }, calls, repeats);
  line("forward_dynamics", p, o, d_fd);
  return 0;
}
