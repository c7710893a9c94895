// Crocoddyl's FDDP and BoxFDDP solvers with the backward pass's dense products compiled for this CPU.
//
// The pip wheel of Crocoddyl is built for baseline x86-64 (SSE2, no FMA: its libcrocoddyl.so has no
// ymm instruction). The backward (Riccati) pass is a chain of dense products per knot, about
// 4 nx^3 flops with nx = 2 nv (58 on G1, 70 on ergoCub), sequential over the knots, and it was
// 25-40 % of an FDDP iteration on the knee-knocker crossings (measured). These classes override the
// two steps of SolverDDP that hold those products, computeActionValueFunction (Q function) and
// computeValueFunction (V function), with the same operations in the same order as Crocoddyl 3.2's
// src/core/solvers/ddp.cpp; everything else (gains, box QP, line search, regularisation, stopping) is
// Crocoddyl's own. setup.py compiles this file with AVX2 and FMA where the building machine has them.
// The results then differ from Crocoddyl's only by rounding (FMA); tests compare them.
//
// EIGEN_MAX_ALIGN_BYTES stays 16 (setup.py), as in the libraries this links to: their Eigen objects
// are laid out and aligned for SSE2, and this code reads and writes them. The file is compiled with
// hidden visibility, so that its Eigen kernels are not interposed by libcrocoddyl's (same symbols).

#include <pinocchio/container/boost-container-limits.hpp>  // (from pinocchio/deprecated)
#include <pinocchio/fwd.hpp>

#include <boost/python.hpp>

#include <crocoddyl/core/optctrl/shooting.hpp>
#include <crocoddyl/core/solvers/box-fddp.hpp>
#include <crocoddyl/core/solvers/fddp.hpp>

#include <cmath>
#include <memory>

namespace bp = boost::python;

namespace mcplan {

typedef crocoddyl::ActionModelAbstractTpl<double> ActionModelAbstract;
typedef crocoddyl::ActionDataAbstractTpl<double> ActionDataAbstract;
typedef crocoddyl::ShootingProblemTpl<double> ShootingProblem;

template <class Solver>
class HostRiccati : public Solver {
 public:
  explicit HostRiccati(std::shared_ptr<ShootingProblem> problem) : Solver(problem) {}

  // Q_t = l_t + V_{t+1} o f_t, linearised: the products F^T V' F and F^T V' with V' = V_{t+1}
  void computeActionValueFunction(const std::size_t t, const std::shared_ptr<ActionModelAbstract>& model,
                                  const std::shared_ptr<ActionDataAbstract>& data) override {
    const std::size_t nu = model->get_nu();
    const Eigen::MatrixXd& Vxx_p = this->Vxx_[t + 1];
    const Eigen::VectorXd& Vx_p = this->Vx_[t + 1];
    this->FxTVxx_p_.noalias() = data->Fx.transpose() * Vxx_p;
    this->Qx_[t] = data->Lx;
    this->Qx_[t].noalias() += data->Fx.transpose() * Vx_p;
    this->Qxx_[t] = data->Lxx;
    this->Qxx_[t].noalias() += this->FxTVxx_p_ * data->Fx;
    if (nu != 0) {
      this->FuTVxx_p_[t].noalias() = data->Fu.transpose() * Vxx_p;
      this->Qu_[t] = data->Lu;
      this->Qu_[t].noalias() += data->Fu.transpose() * Vx_p;
      this->Quu_[t] = data->Luu;
      this->Quu_[t].noalias() += this->FuTVxx_p_[t] * data->Fu;
      this->Qxu_[t] = data->Lxu;
      this->Qxu_[t].noalias() += this->FxTVxx_p_ * data->Fu;
      if (!std::isnan(this->preg_)) {
        this->Quu_[t].diagonal().array() += this->preg_;
      }
    }
  }

  // V_t from Q_t and the gains (K, k) that computeGains found
  void computeValueFunction(const std::size_t t, const std::shared_ptr<ActionModelAbstract>& model) override {
    const std::size_t nu = model->get_nu();
    this->Vx_[t] = this->Qx_[t];
    this->Vxx_[t] = this->Qxx_[t];
    if (nu != 0) {
      this->Quuk_[t].noalias() = this->Quu_[t] * this->k_[t];
      this->Vx_[t].noalias() -= this->K_[t].transpose() * this->Qu_[t];
      this->Vxx_[t].noalias() -= this->Qxu_[t] * this->K_[t];
    }
    this->Vxx_tmp_ = 0.5 * (this->Vxx_[t] + this->Vxx_[t].transpose());
    this->Vxx_[t] = this->Vxx_tmp_;
    if (!std::isnan(this->preg_)) {
      this->Vxx_[t].diagonal().array() += this->preg_;
    }
    if (!this->is_feasible_) {   // the gradient at the end of the interval (the rollout's state)
      this->Vx_[t].noalias() += this->Vxx_[t] * this->fs_[t];
    }
  }
};

typedef HostRiccati<crocoddyl::SolverFDDP> SolverFDDP;
typedef HostRiccati<crocoddyl::SolverBoxFDDP> SolverBoxFDDP;

}  // namespace mcplan

BOOST_PYTHON_MODULE(_riccati) {
  bp::import("crocoddyl");
  bp::class_<mcplan::SolverFDDP, bp::bases<crocoddyl::SolverFDDP>, boost::noncopyable>(
      "SolverFDDP", "crocoddyl.SolverFDDP with its backward pass compiled for this CPU (see _riccati.cpp).",
      bp::init<std::shared_ptr<mcplan::ShootingProblem>>(bp::args("self", "problem")));
  bp::class_<mcplan::SolverBoxFDDP, bp::bases<crocoddyl::SolverBoxFDDP>, boost::noncopyable>(
      "SolverBoxFDDP", "crocoddyl.SolverBoxFDDP with its backward pass compiled for this CPU (see _riccati.cpp).",
      bp::init<std::shared_ptr<mcplan::ShootingProblem>>(bp::args("self", "problem")));
}
