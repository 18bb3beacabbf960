// The true plant from one controller sample to the next, compiled: `substeps` classical RK4
// steps of (q_dot, v_dot) = (v, ABA(q, v, tau + d(t))) under the held torque, each stage's
// ABA called straight from C++ (eq 1 of the paper, integrated as sfsmc.simulation.loop.Integrator does).
//
// Why it exists: from Python each ABA call of a 2- to 7-joint arm costs 3-8 us, most of it
// the binding's argument conversion, and the RK4 stages around it as much again; here one
// call from Python advances the whole sample. The arithmetic is the Python integrator's, in
// the same order, and the ABA is the one Pinocchio's library instantiates for its own Python
// bindings (Eigen::Ref arguments, LOCAL convention), so the two paths agree bit for bit on
// models without unbounded joints (tests/simulation/test_native.py checks it).
//
// The model is rebuilt here from its arrays (joint kinds, parents, placements, inertias,
// armature, gravity): handing a pinocchio::Model across would need Boost.Python (or its
// serialization, which takes minutes to compile). Plain C ABI, loaded with ctypes.

#if __has_include(<pinocchio/multibody.hpp>)
#include <pinocchio/multibody.hpp>  // Pinocchio >= 4
#else
#include <pinocchio/multibody/data.hpp>
#include <pinocchio/multibody/model.hpp>
#endif
#include <pinocchio/algorithm/aba.hpp>

#include <algorithm>
#include <cmath>
#include <exception>
#include <stdexcept>
#include <string>
#include <vector>

namespace {

using pinocchio::JointCollectionDefaultTpl;
using Vector = Eigen::VectorXd;
using ConstRef = Eigen::Ref<const Vector>;

// Joint kinds, in the order of sfsmc.simulation.plant_step.plant.JOINT_KINDS.
enum Kind {
  REVOLUTE_X, REVOLUTE_Y, REVOLUTE_Z, REVOLUTE_UNALIGNED,
  UNBOUNDED_X, UNBOUNDED_Y, UNBOUNDED_Z, UNBOUNDED_UNALIGNED,
  PRISMATIC_X, PRISMATIC_Y, PRISMATIC_Z, PRISMATIC_UNALIGNED,
};

struct Plant {
  pinocchio::Model model;
  pinocchio::Data data;
  Vector config, v, tau;           // ABA's arguments (config has nq entries)
  Vector q1, v1, q2, v2, q3, v3, q4, v4, a1, a2, a3, a4;  // RK4 state and stages (nv)
  std::vector<int> plain_q, plain_v, cos_q, unbounded_v;  // joint positions -> configuration
  // Buffers bound by sfsmc_plant_bind for sfsmc_plant_step (owned by the Python caller).
  double* state = nullptr;
  const double* torque = nullptr;
  const double* disturbance = nullptr;
  long disturbance_rows = 0;
  int substeps = 0;
  double h = 0.0;
  // Plant effects the nominal model leaves out (sfsmc_plant_effects); none by default, and
  // then the step is exactly the rigid-body RK4 above.
  bool effects = false;
  Vector coulomb, viscous, lag;     // F_c, F_v + b, actuator time constants (0: no lag) (nv)
  double* actuator = nullptr;       // the actuators' torque state (nv, owned by the caller)
  Vector u1, u2, u3, u4, du1, du2, du3, du4;  // RK4 stages of the actuator state
  std::vector<int> stuck;           // joints held at rest in this RK4 step
  Vector slip;                      // +-1: the direction a sliding joint's friction opposes
  Vector torque_s;                  // a stage's joint torque
  // The velocity observer's buffers (sfsmc_observer_bind, owned by the Python caller), when
  // this model is the law's nominal one (sfsmc.simulation.observer).
  double* observer = nullptr;        // (5, nv): q_hat, v_hat, d_hat, r1, r2
  double* measured = nullptr;        // y, the measured positions (nv)
  const double* applied = nullptr;   // the torque applied over the last sample (nv)
  std::vector<double> observer_gains;  // (5, nv): rows l_q, l_v, l_d, l_1, l_2 of each joint
  std::vector<double> observer_modes;  // (6, nv): c, s, k_q1, k_q2, k_v1, k_v2 (0: no mode)
  double observer_h = 0.0;
  // One run's loop arrays (sfsmc_observer_bind_run), or none: y and the applied torque are
  // then written by the caller before each sfsmc_observer_step. true_position (nv, the plant's
  // state, advanced in place), noise (rows, nv: the run's standard normals, row k read at
  // sample k), torques (rows, nv: row k - 1 applied over the last sample), seen_q and seen_v
  // (rows, nv: what the law sees, the estimate of sample k written to row k + delay), the
  // encoder's std [rad] and step [rad] (0: none).
  const double* true_position = nullptr;
  const double* noise = nullptr;
  const double* torques = nullptr;
  double* seen_q = nullptr;
  double* seen_v = nullptr;
  long rows = 0, delay = 0;
  double noise_std = 0.0, resolution = 0.0;
  Vector no_disturbance;             // zeros (nv): ABA of the applied torque alone
};

pinocchio::JointModel joint_of(int kind, const Eigen::Vector3d& axis) {
  using namespace pinocchio;
  switch (kind) {
    case REVOLUTE_X: return JointModelRX();
    case REVOLUTE_Y: return JointModelRY();
    case REVOLUTE_Z: return JointModelRZ();
    case REVOLUTE_UNALIGNED: return JointModelRevoluteUnaligned(axis);
    case UNBOUNDED_X: return JointModelRUBX();
    case UNBOUNDED_Y: return JointModelRUBY();
    case UNBOUNDED_Z: return JointModelRUBZ();
    case UNBOUNDED_UNALIGNED: return JointModelRevoluteUnboundedUnaligned(axis);
    case PRISMATIC_X: return JointModelPX();
    case PRISMATIC_Y: return JointModelPY();
    case PRISMATIC_Z: return JointModelPZ();
    case PRISMATIC_UNALIGNED: return JointModelPrismaticUnaligned(axis);
    default: throw std::invalid_argument("unknown joint kind " + std::to_string(kind));
  }
}

// pinocchio::computeMinverse(model, data, q), its three passes run as Pinocchio runs them
// (pinocchio/src/algorithm/aba.hxx, impl::computeMinverse), but each joint's pass dispatched
// over the 12 joint kinds a Plant can hold instead of all 25 of Pinocchio's joint variant:
// the same per-joint code (the passes' algo<Joint>), so the same arithmetic, bit for bit. The
// library instantiates only the (model, data) overload, so calling computeMinverse(q) here made
// g++ instantiate every pass for every joint type (Composite and Mimic included): ~45 s of the
// ~90 s build (28 s without).
// Calls algo(joint model, joint data) with the joint's own types, for the kinds a Plant holds.
template <class JointModelT, class Algo>
bool run_if(const pinocchio::JointModel& jmodel, pinocchio::JointData& jdata, const Algo& algo) {
  const JointModelT* model = boost::get<JointModelT>(&jmodel.toVariant());
  if (model == nullptr) return false;
  algo(*model, boost::get<typename JointModelT::JointDataDerived>(jdata.toVariant()));
  return true;
}

template <class Algo>
void run_pass(const pinocchio::JointModel& jmodel, pinocchio::JointData& jdata, const Algo& algo) {
  using namespace pinocchio;
  if (run_if<JointModelRX>(jmodel, jdata, algo) || run_if<JointModelRY>(jmodel, jdata, algo) ||
      run_if<JointModelRZ>(jmodel, jdata, algo) ||
      run_if<JointModelRevoluteUnaligned>(jmodel, jdata, algo) ||
      run_if<JointModelRUBX>(jmodel, jdata, algo) || run_if<JointModelRUBY>(jmodel, jdata, algo) ||
      run_if<JointModelRUBZ>(jmodel, jdata, algo) ||
      run_if<JointModelRevoluteUnboundedUnaligned>(jmodel, jdata, algo) ||
      run_if<JointModelPX>(jmodel, jdata, algo) || run_if<JointModelPY>(jmodel, jdata, algo) ||
      run_if<JointModelPZ>(jmodel, jdata, algo) ||
      run_if<JointModelPrismaticUnaligned>(jmodel, jdata, algo))
    return;
  throw std::invalid_argument("computeMinverse: a joint kind a Plant cannot hold");
}

void compute_minverse(const pinocchio::Model& model, pinocchio::Data& data, const ConstRef& q) {
  using namespace pinocchio;
  using JointIndex = Model::JointIndex;
  PINOCCHIO_CHECK_ARGUMENT_SIZE(
      q.size(), model.nq, "The joint configuration vector is not of right size");
  data.Minv.template triangularView<Eigen::Upper>().setZero();
  using Pass1 = impl::ComputeMinverseForwardStep1<double, 0, JointCollectionDefaultTpl, ConstRef>;
  for (JointIndex i = 1; i < (JointIndex)model.njoints; ++i)
    run_pass(model.joints[i], data.joints[i],
             [&](const auto& jm, auto& jd) { Pass1::algo(jm, jd, model, data, q); });
  data.Fcrb[0].setZero();
  using Pass2 = impl::ComputeMinverseBackwardStep<double, 0, JointCollectionDefaultTpl>;
  for (JointIndex i = (JointIndex)model.njoints - 1; i > 0; --i)
    run_pass(model.joints[i], data.joints[i],
             [&](const auto& jm, auto& jd) { Pass2::algo(jm, jd, model, data); });
  using Pass3 = impl::ComputeMinverseForwardStep2<double, 0, JointCollectionDefaultTpl>;
  for (JointIndex i = 1; i < (JointIndex)model.njoints; ++i)
    run_pass(model.joints[i], data.joints[i],
             [&](const auto& jm, auto& jd) { Pass3::algo(jm, jd, model, data); });
}

// ABA at joint positions q (nv), as sfsmc.model.robot.Robot.configuration maps them.
void acceleration(Plant& p, const Vector& q, const Vector& v, const double* tau, const double* d,
                  Vector& out) {
  const int nv = p.model.nv;
  for (size_t i = 0; i < p.plain_q.size(); ++i) p.config[p.plain_q[i]] = q[p.plain_v[i]];
  for (size_t i = 0; i < p.cos_q.size(); ++i) {
    const double angle = q[p.unbounded_v[i]];
    p.config[p.cos_q[i]] = std::cos(angle);
    p.config[p.cos_q[i] + 1] = std::sin(angle);
  }
  for (int j = 0; j < nv; ++j) p.tau[j] = tau[j] + d[j];
  out = pinocchio::aba<double, 0, JointCollectionDefaultTpl, ConstRef, ConstRef, ConstRef>(
      p.model, p.data, ConstRef(p.config), ConstRef(v), ConstRef(p.tau),
      pinocchio::Convention::LOCAL);
}

// One RK4 stage with the plant's effects: the joint torque u + d - (F_v + b) v - F_c slip on
// the sliding joints, ABA, then the joints held at rest get the friction torque that keeps
// their acceleration at zero: lambda = (M^-1)_SS^-1 a0_S, a = a0 - (M^-1)_:S lambda, a_S = 0.
// Returns lambda (one entry a held joint) in `hold`.
void effect_acceleration(Plant& p, const Vector& q, const Vector& v, const double* u,
                         const double* d, Vector& out, Vector& hold) {
  const int nv = p.model.nv;
  for (int j = 0; j < nv; ++j) p.torque_s[j] = u[j] - p.viscous[j] * v[j] - p.coulomb[j] * p.slip[j];
  acceleration(p, q, v, p.torque_s.data(), d, out);
  const int m = static_cast<int>(p.stuck.size());
  hold.resize(m);
  if (m == 0) return;
  compute_minverse(p.model, p.data, ConstRef(p.config));
  // data.Minv holds the upper triangle
  auto minv = [&p](int a, int b) { return a <= b ? p.data.Minv(a, b) : p.data.Minv(b, a); };
  Eigen::MatrixXd block(m, m);
  Vector rhs(m);
  for (int a = 0; a < m; ++a) {
    rhs[a] = out[p.stuck[a]];
    for (int b = 0; b < m; ++b) block(a, b) = minv(p.stuck[a], p.stuck[b]);
  }
  hold = block.ldlt().solve(rhs);
  for (int j = 0; j < nv; ++j) {
    double correction = 0.0;
    for (int a = 0; a < m; ++a) correction += minv(j, p.stuck[a]) * hold[a];
    out[j] -= correction;
  }
  for (int a = 0; a < m; ++a) out[p.stuck[a]] = 0.0;
}

// The stick/slip decision at the start of an RK4 step (the state q1, v1): a joint with
// friction at rest (v = 0 exactly) is held if the torque that keeps it at rest is within its
// friction level, |lambda_i| <= F_c,i; the held joint whose need exceeds it most is released
// (it slides towards sign(lambda_i), friction against it) and the rest solved again. A moving
// joint's friction opposes its velocity for the whole step. Leaves stage 1's acceleration in
// p.a1.
void decide_stick_slip(Plant& p, const double* u, const double* d) {
  const int nv = p.model.nv;
  p.stuck.clear();
  for (int j = 0; j < nv; ++j) {
    p.slip[j] = 0.0;
    if (p.coulomb[j] > 0.0) {
      if (p.v1[j] == 0.0) p.stuck.push_back(j);
      else p.slip[j] = p.v1[j] > 0.0 ? 1.0 : -1.0;
    }
  }
  Vector hold;
  while (true) {
    effect_acceleration(p, p.q1, p.v1, u, d, p.a1, hold);
    int worst = -1;
    double ratio = 1.0;
    for (size_t a = 0; a < p.stuck.size(); ++a) {
      const double r = std::abs(hold[a]) / p.coulomb[p.stuck[a]];
      if (r > ratio) { ratio = r; worst = static_cast<int>(a); }
    }
    if (worst < 0) return;
    p.slip[p.stuck[worst]] = hold[worst] > 0.0 ? 1.0 : -1.0;
    p.stuck.erase(p.stuck.begin() + worst);
  }
}

// One sample with effects (see sfsmc.simulation.effects for the same steps in Python).
int advance_effects(Plant& p, double* state, const double* tau, const double* d, int substeps,
                    double h, bool first) {
  const int nv = p.model.nv;
  p.q1 = Eigen::Map<const Vector>(state, nv);
  p.v1 = Eigen::Map<const Vector>(state + nv, nv);
  bool lagged = false;
  for (int j = 0; j < nv; ++j) lagged = lagged || p.lag[j] > 0.0;
  Vector command(nv), unused;
  for (int j = 0; j < nv; ++j) {
    if (p.lag[j] > 0.0 && first) p.actuator[j] = tau[j];  // the actuator starts at the command
    p.u1[j] = p.lag[j] > 0.0 ? p.actuator[j] : tau[j];
  }
  const double half = 0.5 * h, sixth = h / 6.0;
  auto rate = [&p, tau, nv](const Vector& u, Vector& out) {
    for (int j = 0; j < nv; ++j) out[j] = p.lag[j] > 0.0 ? (tau[j] - u[j]) / p.lag[j] : 0.0;
  };
  for (int s = 0; s < substeps; ++s) {
    const double* d0 = d + 2 * s * nv;
    decide_stick_slip(p, p.u1.data(), d0);
    rate(p.u1, p.du1);
    for (int j = 0; j < nv; ++j) {
      p.q2[j] = p.q1[j] + half * p.v1[j];
      p.v2[j] = p.v1[j] + half * p.a1[j];
      p.u2[j] = p.u1[j] + half * p.du1[j];
    }
    effect_acceleration(p, p.q2, p.v2, p.u2.data(), d0 + nv, p.a2, unused);
    rate(p.u2, p.du2);
    for (int j = 0; j < nv; ++j) {
      p.q3[j] = p.q1[j] + half * p.v2[j];
      p.v3[j] = p.v1[j] + half * p.a2[j];
      p.u3[j] = p.u1[j] + half * p.du2[j];
    }
    effect_acceleration(p, p.q3, p.v3, p.u3.data(), d0 + nv, p.a3, unused);
    rate(p.u3, p.du3);
    for (int j = 0; j < nv; ++j) {
      p.q4[j] = p.q1[j] + h * p.v3[j];
      p.v4[j] = p.v1[j] + h * p.a3[j];
      p.u4[j] = p.u1[j] + h * p.du3[j];
    }
    effect_acceleration(p, p.q4, p.v4, p.u4.data(), d0 + 2 * nv, p.a4, unused);
    rate(p.u4, p.du4);
    for (int j = 0; j < nv; ++j) {
      const double v = p.v1[j];
      p.q1[j] += sixth * (v + 2.0 * p.v2[j] + 2.0 * p.v3[j] + p.v4[j]);
      p.v1[j] = v + sixth * (p.a1[j] + 2.0 * p.a2[j] + 2.0 * p.a3[j] + p.a4[j]);
      p.u1[j] += sixth * (p.du1[j] + 2.0 * p.du2[j] + 2.0 * p.du3[j] + p.du4[j]);
      // a sliding joint whose velocity turned within the step stopped in it: at rest now,
      // and the next step's decision holds it or lets it slide the other way
      if (p.slip[j] != 0.0 && p.slip[j] * p.v1[j] < 0.0) p.v1[j] = 0.0;
    }
  }
  Eigen::Map<Vector>(state, nv) = p.q1;
  Eigen::Map<Vector>(state + nv, nv) = p.v1;
  if (lagged)
    for (int j = 0; j < nv; ++j)
      if (p.lag[j] > 0.0) p.actuator[j] = p.u1[j];
  return 0;
}

thread_local std::string last_error;

}  // namespace

extern "C" {

// The last error of sfsmc_plant_new, or "".
const char* sfsmc_last_error() { return last_error.c_str(); }

// A plant of njoints joints (joint 0 the universe, ignored). Per joint i: kinds[i], parents[i],
// placements[12 i ..] (rotation row-major, then translation), axes[3 i ..] (for the unaligned
// kinds), inertias[10 i ..] (mass, lever, then the rotational inertia at the centre of mass:
// xx, xy, yy, xz, yz, zz); armature (nv), gravity (3). Returns NULL on error (sfsmc_last_error).
void* sfsmc_plant_new(int njoints, const int* kinds, const int* parents, const double* placements,
                      const double* axes, const double* inertias, const double* armature,
                      const double* gravity) {
  try {
    auto* p = new Plant();
    pinocchio::Model& m = p->model;
    for (int i = 1; i < njoints; ++i) {
      const double* P = placements + 12 * i;
      Eigen::Matrix3d R;
      R << P[0], P[1], P[2], P[3], P[4], P[5], P[6], P[7], P[8];
      const pinocchio::SE3 placement(R, Eigen::Vector3d(P[9], P[10], P[11]));
      const Eigen::Vector3d axis(axes[3 * i], axes[3 * i + 1], axes[3 * i + 2]);
      m.addJoint(parents[i], joint_of(kinds[i], axis), placement, "joint" + std::to_string(i));
      const double* I = inertias + 10 * i;
      Eigen::Matrix3d rotational;
      rotational << I[4], I[5], I[7], I[5], I[6], I[8], I[7], I[8], I[9];
      m.inertias[i] = pinocchio::Inertia(I[0], Eigen::Vector3d(I[1], I[2], I[3]), rotational);
    }
    m.armature = Eigen::Map<const Vector>(armature, m.nv);
    m.gravity.linear(Eigen::Vector3d(gravity[0], gravity[1], gravity[2]));
    p->data = pinocchio::Data(m);
    for (int i = 1; i < njoints; ++i) {
      const int iq = m.idx_qs[i], iv = m.idx_vs[i];  // the joint's idx_q(), idx_v()
      if (m.nqs[i] == m.nvs[i]) {
        for (int k = 0; k < m.nqs[i]; ++k) {
          p->plain_q.push_back(iq + k);
          p->plain_v.push_back(iv + k);
        }
      } else {  // unbounded revolute: (cos theta, sin theta)
        p->cos_q.push_back(iq);
        p->unbounded_v.push_back(iv);
      }
    }
    p->config = Vector::Zero(m.nq);
    p->tau = Vector::Zero(m.nv);
    for (Vector* x : {&p->v, &p->q1, &p->v1, &p->q2, &p->v2, &p->q3, &p->v3, &p->q4, &p->v4,
                      &p->a1, &p->a2, &p->a3, &p->a4, &p->coulomb, &p->viscous, &p->lag,
                      &p->u1, &p->u2, &p->u3, &p->u4, &p->du1, &p->du2, &p->du3, &p->du4,
                      &p->slip, &p->torque_s})
      *x = Vector::Zero(m.nv);
    last_error.clear();
    return p;
  } catch (const std::exception& error) {
    last_error = error.what();
    return nullptr;
  }
}

void sfsmc_plant_free(void* plant) { delete static_cast<Plant*>(plant); }

// q_ddot = ABA(q, v, tau) at joint positions q (nv); a (nv) is written. Returns 0.
int sfsmc_plant_aba(void* plant, const double* q, const double* v, const double* tau, double* a) {
  Plant& p = *static_cast<Plant*>(plant);
  const int nv = p.model.nv;
  p.q1 = Eigen::Map<const Vector>(q, nv);
  p.v1 = Eigen::Map<const Vector>(v, nv);
  const Vector zero = Vector::Zero(nv);
  acceleration(p, p.q1, p.v1, tau, zero.data(), p.a1);
  Eigen::Map<Vector>(a, nv) = p.a1;
  return 0;
}

// One sample: state (2 nv: q then v) advanced in place by `substeps` RK4 steps of length h
// under the torque tau (nv) plus the disturbance d at every half step (2 substeps + 1 rows of
// nv). The same arithmetic, in the same order, as sfsmc.simulation.loop.Integrator with the kernels
// rk4_stage and rk4_combine. Returns 0, or 1 if Pinocchio threw.
int sfsmc_plant_advance(void* plant, double* state, const double* tau, const double* d,
                        int substeps, double h) {
  Plant& p = *static_cast<Plant*>(plant);
  const int nv = p.model.nv;
  try {
    if (p.effects) return advance_effects(p, state, tau, d, substeps, h, false);
    p.q1 = Eigen::Map<const Vector>(state, nv);
    p.v1 = Eigen::Map<const Vector>(state + nv, nv);
    const double half = 0.5 * h, sixth = h / 6.0;
    for (int s = 0; s < substeps; ++s) {
      const double* d0 = d + 2 * s * nv;
      acceleration(p, p.q1, p.v1, tau, d0, p.a1);
      for (int j = 0; j < nv; ++j) {
        p.q2[j] = p.q1[j] + half * p.v1[j];
        p.v2[j] = p.v1[j] + half * p.a1[j];
      }
      acceleration(p, p.q2, p.v2, tau, d0 + nv, p.a2);
      for (int j = 0; j < nv; ++j) {
        p.q3[j] = p.q1[j] + half * p.v2[j];
        p.v3[j] = p.v1[j] + half * p.a2[j];
      }
      acceleration(p, p.q3, p.v3, tau, d0 + nv, p.a3);
      for (int j = 0; j < nv; ++j) {
        p.q4[j] = p.q1[j] + h * p.v3[j];
        p.v4[j] = p.v1[j] + h * p.a3[j];
      }
      acceleration(p, p.q4, p.v4, tau, d0 + 2 * nv, p.a4);
      for (int j = 0; j < nv; ++j) {
        const double v = p.v1[j];
        p.q1[j] += sixth * (v + 2.0 * p.v2[j] + 2.0 * p.v3[j] + p.v4[j]);
        p.v1[j] = v + sixth * (p.a1[j] + 2.0 * p.a2[j] + 2.0 * p.a3[j] + p.a4[j]);
      }
    }
    Eigen::Map<Vector>(state, nv) = p.q1;
    Eigen::Map<Vector>(state + nv, nv) = p.v1;
    return 0;
  } catch (const std::exception& error) {
    last_error = error.what();
    return 1;
  }
}

// Bind the buffers of a run: the (2, nv) state, the nv held torques, the disturbance at every
// half step of the run (rows = 2 substeps K + 1 rows of nv), the RK4 substeps and step h. The
// caller keeps them alive, unmoved, while it calls sfsmc_plant_step.
void sfsmc_plant_bind(void* plant, double* state, const double* torque, const double* disturbance,
                      long rows, int substeps, double h) {
  Plant& p = *static_cast<Plant*>(plant);
  p.state = state;
  p.torque = torque;
  p.disturbance = disturbance;
  p.disturbance_rows = rows;
  p.substeps = substeps;
  p.h = h;
}

// Sample k to k + 1 on the bound buffers (sfsmc_plant_advance with d at sample k's rows).
// Returns 1 for a k whose rows lie outside the bound disturbance.
int sfsmc_plant_step(void* plant, long k) {
  Plant& p = *static_cast<Plant*>(plant);
  if (p.state == nullptr || k < 0 || 2L * p.substeps * (k + 1) + 1 > p.disturbance_rows) {
    last_error = "sample " + std::to_string(k) + " is outside the bound run";
    return 1;
  }
  const double* d = p.disturbance + 2L * p.substeps * k * p.model.nv;
  if (p.effects) {
    try {
      return advance_effects(p, p.state, p.torque, d, p.substeps, p.h, k == 0);
    } catch (const std::exception& error) {
      last_error = error.what();
      return 1;
    }
  }
  return sfsmc_plant_advance(plant, p.state, p.torque, d, p.substeps, p.h);
}

// The plant's effects (nv each): Coulomb friction F_c [N m], the viscous coefficient F_v + b
// [N m s/rad], actuator time constants [s] (0: none) and the actuators' torque state (nv,
// owned by the caller; set to the command at sample 0). All zero: the rigid-body step.
void sfsmc_plant_effects(void* plant, const double* coulomb, const double* viscous,
                         const double* lag, double* actuator) {
  Plant& p = *static_cast<Plant*>(plant);
  const int nv = p.model.nv;
  p.coulomb = Eigen::Map<const Vector>(coulomb, nv);
  p.viscous = Eigen::Map<const Vector>(viscous, nv);
  p.lag = Eigen::Map<const Vector>(lag, nv);
  p.actuator = actuator;
  p.effects = (p.coulomb.array() != 0).any() || (p.viscous.array() != 0).any() ||
              (p.lag.array() != 0).any();
}

// Bind the observer's buffers: its (5, nv) state (q_hat, v_hat, d_hat, r1, r2), the measured
// positions and the applied torques (nv each, rewritten by the caller before every step), its
// gains ((5, nv): l_q, l_v, l_d, l_1, l_2 of each joint, copied), each joint's resonant mode
// ((6, nv): c, s, k_q1, k_q2, k_v1, k_v2, copied; all 0 where it has none) and the sampling
// period h. The caller keeps them alive, unmoved.
void sfsmc_observer_bind(void* plant, double* state, double* measured,
                         const double* applied, const double* gains, const double* modes,
                         double h) {
  Plant& p = *static_cast<Plant*>(plant);
  p.observer = state;
  p.measured = measured;
  p.applied = applied;
  p.observer_gains.assign(gains, gains + 5 * p.model.nv);
  p.observer_modes.assign(modes, modes + 6 * p.model.nv);
  p.observer_h = h;
  p.no_disturbance = Vector::Zero(p.model.nv);
}

// One run's loop arrays bound to the bound observer (the Plant fields above): each
// sfsmc_observer_sample(k) then reads the encoder, runs the observer and the delay line of
// sfsmc.simulation.sensing.Sensor for sample k >= 1, with no call from Python in between. The
// caller writes rows 0 of seen_q, seen_v (the first sample) and keeps the buffers alive, unmoved.
void sfsmc_observer_bind_run(void* plant, const double* true_position, const double* noise,
                             double std, double resolution, const double* torques, double* seen_q,
                             double* seen_v, long rows, long delay) {
  Plant& p = *static_cast<Plant*>(plant);
  p.true_position = true_position;
  p.noise = noise;
  p.noise_std = std;
  p.resolution = resolution;
  p.torques = torques;
  p.seen_q = seen_q;
  p.seen_v = seen_v;
  p.rows = rows;
  p.delay = delay;
}

}  // extern "C"

namespace {

// The observer's predict-correct sample on the bound state from p.measured and the torque
// applied over the last sample: a = ABA(q_hat, v_hat, tau) of this model, then sfsmc.simulation.observer.observer_step's
// arithmetic, in its order. Returns 0, or 1 if Pinocchio threw.
int observe(Plant& p, const double* applied) {
  const int nv = p.model.nv;
  try {
    double* s = p.observer;
    p.q1 = Eigen::Map<const Vector>(s, nv);
    p.v1 = Eigen::Map<const Vector>(s + nv, nv);
    acceleration(p, p.q1, p.v1, applied, p.no_disturbance.data(), p.a1);
    const double h = p.observer_h;
    const double* g = p.observer_gains.data();
    const double* z = p.observer_modes.data();
    for (int i = 0; i < nv; ++i) {
      const double l_q = g[i], l_v = g[nv + i], l_d = g[2 * nv + i];
      const double a = p.a1[i] + s[2 * nv + i];
      double q_pred = s[i] + h * s[nv + i] + 0.5 * h * h * a;
      double v_pred = s[nv + i] + h * a;
      const double c = z[i], sn = z[nv + i];
      const bool moving = c != 0.0 || sn != 0.0;
      double r1_pred = 0.0, r2_pred = 0.0;
      if (moving) {  // the tone's mode: its integrals over the sample, then its rotation
        const double r1 = s[3 * nv + i], r2 = s[4 * nv + i];
        q_pred += z[2 * nv + i] * r1 + z[3 * nv + i] * r2;
        v_pred += z[4 * nv + i] * r1 + z[5 * nv + i] * r2;
        r1_pred = c * r1 + sn * r2;
        r2_pred = c * r2 - sn * r1;
      }
      const double r = p.measured[i] - q_pred;
      s[i] = q_pred + l_q * r;
      s[nv + i] = v_pred + l_v / h * r;
      s[2 * nv + i] = s[2 * nv + i] + l_d / (h * h) * r;
      if (moving) {
        s[3 * nv + i] = r1_pred + g[3 * nv + i] / (h * h) * r;
        s[4 * nv + i] = r2_pred + g[4 * nv + i] / (h * h) * r;
      }
    }
    return 0;
  } catch (const std::exception& error) {
    last_error = error.what();
    return 1;
  }
}

}  // namespace

extern "C" {

// One predict-correct sample of the observer on the bound buffers (y and the applied torque
// written by the caller). Returns 0, or 1 if unbound or Pinocchio threw.
int sfsmc_observer_step(void* plant) {
  Plant& p = *static_cast<Plant*>(plant);
  if (p.observer == nullptr) {
    last_error = "observer step before sfsmc_observer_bind";
    return 1;
  }
  return observe(p, p.applied);
}

// Sample k >= 1 of one run on its bound loop arrays: the encoder's y = rint((true_position +
// std noise[k]) / resolution) resolution (sfsmc.simulation.sensing.measure_sample's arithmetic
// in its order; std = 0 or resolution = 0 skip the noise or the rounding), the observer on the
// torque of row k - 1, and the delay line: rows k <= delay of seen_q, seen_v take row 0's (the
// first sample's), the estimate goes to row k + delay (if the run has it). Returns 0, or 1 if
// unbound, k is outside [1, rows) or Pinocchio threw.
int sfsmc_observer_sample(void* plant, long k) {
  Plant& p = *static_cast<Plant*>(plant);
  if (p.observer == nullptr || p.seen_q == nullptr || k < 1 || k >= p.rows) {
    last_error = "observer sample outside its bound run (sfsmc_observer_bind_run)";
    return 1;
  }
  const int nv = p.model.nv;
  const double* w = p.noise_std > 0.0 ? p.noise + k * nv : nullptr;
  for (int i = 0; i < nv; ++i) {
    double x = p.true_position[i];
    if (w != nullptr) x = x + p.noise_std * w[i];
    if (p.resolution > 0.0) x = std::nearbyint(x / p.resolution) * p.resolution;
    p.measured[i] = x;
  }
  if (observe(p, p.torques + (k - 1) * nv)) return 1;
  if (k <= p.delay) {
    std::copy(p.seen_q, p.seen_q + nv, p.seen_q + k * nv);
    std::copy(p.seen_v, p.seen_v + nv, p.seen_v + k * nv);
  }
  const long ahead = k + p.delay;
  if (ahead < p.rows) {
    std::copy(p.measured, p.measured + nv, p.seen_q + ahead * nv);
    std::copy(p.observer + nv, p.observer + 2 * nv, p.seen_v + ahead * nv);
  }
  return 0;
}

}  // extern "C"
