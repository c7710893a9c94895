// Crocoddyl's FDDP and BoxFDDP solvers with the backward pass's dense products compiled for this CPU,
// and a line search that tries its step lengths two at a time, on two threads.
//
// The backward pass. The pip wheel of Crocoddyl is built for baseline x86-64 (SSE2, no FMA: its
// libcrocoddyl.so has no ymm instruction). The backward (Riccati) pass is a chain of dense products per
// knot, about 4 nx^3 flops with nx = 2 nv (58 on G1, 70 on ergoCub), sequential over the knots, and it
// was 25-40 % of an FDDP iteration on the knee-knocker crossings (measured). These classes override the
// two steps of SolverDDP that hold those products, computeActionValueFunction (Q function) and
// computeValueFunction (V function), with the same operations in the same order as Crocoddyl 3.2's
// src/core/solvers/ddp.cpp. setup.py compiles this file with AVX2 and FMA where the building machine
// has them. The results then differ from Crocoddyl's only by rounding (FMA); tests compare them.
//
// The line search. FDDP tries the step lengths 1, 1/2, 1/4, ... in turn, one rollout each (a forward
// simulation over all knots, inherently sequential), and takes the first whose cost decrease passes
// the acceptance test. On the knee-knocker crossings an iteration needs 3-4 rollouts on average
// (ergoCub: 265 in 70 iterations, at about 65 ms each; measured), while the second core idles. With
// the problem's nthreads >= 2, `solve` here (SolverFDDP::solve with its loop over the step lengths
// replaced) tries them in pairs: the second of a pair on a second set of action datas (the twin) and
// trajectories. It then applies Crocoddyl's acceptance test to them in order, so it takes the step
// that trying them in turn would take. When the second of a pair is taken, the two sets of datas trade
// places in the problem (ShootingProblem::updateNode): the next calcDiff reads the taken rollout's
// datas. Making the twin faults in as much memory as the problem's datas (3.8 MB a knot on ergoCub,
// 2.6 s for 379 knots in a new process; measured), so a low-priority thread makes it while the solve
// goes on, which meanwhile tries the step lengths in turn with the same rollout code; the twin is kept
// between solves, and remade only for the knots whose model changed. With nthreads 1, `solve` is
// Crocoddyl's own.
//
// EIGEN_MAX_ALIGN_BYTES stays 16 (setup.py), as in the libraries this links to: their Eigen objects
// are laid out and aligned for SSE2, and this code reads and writes them; and its heap blocks are
// plain malloc's (EIGEN_MALLOC_ALREADY_ALIGNED), as theirs, since vectors made here are resized and
// freed there and the reverse (Eigen's AVX default, its own 32-byte aligned blocks, crashed in free).
// The file is compiled with hidden visibility, so that its Eigen kernels are not interposed by
// libcrocoddyl's (same symbols).

#include <pinocchio/container/boost-container-limits.hpp>  // (from pinocchio/deprecated)
#include <pinocchio/fwd.hpp>

#include <boost/python.hpp>

#include <crocoddyl/core/optctrl/shooting.hpp>
#include <crocoddyl/core/solvers/box-fddp.hpp>
#include <crocoddyl/core/solvers/fddp.hpp>

#include <omp.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <atomic>
#include <cstdint>
#include <cmath>
#include <exception>
#include <memory>
#include <thread>
#include <type_traits>
#include <utility>
#include <vector>

namespace bp = boost::python;

namespace mcplan {

typedef crocoddyl::ActionModelAbstractTpl<double> ActionModelAbstract;
typedef crocoddyl::ActionDataAbstractTpl<double> ActionDataAbstract;
typedef crocoddyl::ShootingProblemTpl<double> ShootingProblem;
typedef std::vector<std::shared_ptr<ActionDataAbstract>> ActionDatas;


// The twin: a second set of action datas for a problem's knots (T running, then the terminal one),
// made on a background thread at the lowest CPU priority, so that it takes the time the solve leaves
// idle. Datas are remade only for the knots whose model changed since they were made.
//
// The maker thread never drops a shared_ptr. Models made in Python reach C++ as shared_ptrs whose
// deleter releases the Python object (Boost.Python's shared_ptr_deleter, without taking the GIL). After
// a collision round's ShootingProblem.updateModel, the twin's made_for_ held the last reference to the
// node's old model: overwriting it on the maker thread freed that model's Python objects (and
// decremented the shared state's and actuation's Python reference counts) without the GIL, racing the
// solve's Python callback on the main thread. That corrupted the Python heap now and then: the
// suite's rare SIGSEGV (tests/test_riccati.py holds the regression). So the stale entries are
// released in prepare(), and the thread's work list in stop(), both on the calling (Python) thread;
// the maker only fills empty slots.
class TwinDatas {
 public:
  ~TwinDatas() { stop(); }

  // Start making the datas that are missing for `problem`'s models (called with the GIL held)
  void prepare(const ShootingProblem& problem) {
    stop();
    const std::size_t T = problem.get_T();
    datas_.resize(T + 1);
    made_for_.resize(T + 1);
    for (std::size_t t = 0; t <= T; ++t) {
      const std::shared_ptr<ActionModelAbstract>& model = t < T ? problem.get_runningModels()[t] : problem.get_terminalModel();
      if (made_for_[t] != model) {
        datas_[t].reset();      // here, not on the maker thread (see above)
        made_for_[t].reset();
        missing_.emplace_back(t, model);
      }
    }
    ready_.store(missing_.empty(), std::memory_order_release);
    if (missing_.empty()) {
      return;
    }
    stopping_.store(false);
    maker_ = std::thread([this]() {
#ifdef __linux__
      setpriority(PRIO_PROCESS, static_cast<id_t>(syscall(SYS_gettid)), 19);   // this thread only
#endif
      for (const auto& [t, model] : missing_) {
        if (stopping_.load()) {
          return;   // the ones made so far are kept
        }
        datas_[t] = model->createData();   // into empty slots: nothing is released here
        made_for_[t] = model;
      }
      ready_.store(true, std::memory_order_release);
    });
  }

  bool ready() const { return ready_.load(std::memory_order_acquire); }

  // Stop making datas (within one knot) and wait for the thread (called with the GIL held)
  void stop() {
    stopping_.store(true);
    if (maker_.joinable()) {
      maker_.join();
    }
    missing_.clear();
  }

  ActionDatas& datas() { return datas_; }   // (only once ready)

 private:
  ActionDatas datas_;
  std::vector<std::shared_ptr<ActionModelAbstract>> made_for_;   // the model each data was made for
  std::vector<std::pair<std::size_t, std::shared_ptr<ActionModelAbstract>>> missing_;   // the maker's work
  std::thread maker_;
  std::atomic<bool> ready_{false}, stopping_{false};
};

template <class Solver>
class HostRiccati : public Solver {
 public:
  explicit HostRiccati(std::shared_ptr<ShootingProblem> problem) : Solver(problem) {}

  // The line search's step lengths, longest first (solve.step_lengths), set without the warning that
  // SolverDDP::set_alphas prints when the first is not 1
  void set_step_lengths(const std::vector<double>& steps) { this->alphas_ = steps; }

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

  // SolverFDDP::solve (Crocoddyl 3.2, src/core/solvers/fddp.cpp) with its line search in pairs
  bool solve(const std::vector<Eigen::VectorXd>& init_xs, const std::vector<Eigen::VectorXd>& init_us,
             const std::size_t maxiter, const bool is_feasible, const double init_reg) override {
    if (this->problem_->get_nthreads() < 2 || this->alphas_.size() < 2) {
      return Solver::solve(init_xs, init_us, maxiter, is_feasible, init_reg);
    }
    if (this->problem_->is_updated()) {
      this->resizeData();
    }
    twin_.prepare(*this->problem_);
    paired_searches_ = 0;
    const EndOfSolve end_of_solve{*this};   // whichever way solve ends
    xs_twin_ = this->xs_try_;
    us_twin_ = this->us_try_;
    dx_twin_ = this->dx_;
    this->xs_try_[0] = this->problem_->get_x0();
    this->setCandidate(init_xs, init_us, is_feasible);
    this->preg_ = std::isnan(init_reg) ? this->reg_min_ : init_reg;
    this->dreg_ = this->preg_;
    this->was_feasible_ = false;

    bool recalcDiff = true;
    for (this->iter_ = 0; this->iter_ < maxiter; ++this->iter_) {
      while (true) {
        try {
          this->computeDirection(recalcDiff);
        } catch (std::exception&) {
          recalcDiff = false;
          this->increaseRegularization();
          if (this->preg_ == this->reg_max_) {
            return false;
          }
          continue;
        }
        break;
      }
      this->updateExpectedImprovement();
      paired_searches_ += twin_.ready() ? 1 : 0;
      recalcDiff = twin_.ready() ? lineSearchInPairs() : lineSearchInTurn();
      if (this->steplength_ > this->th_stepdec_) {
        this->decreaseRegularization();
      }
      if (this->steplength_ <= this->th_stepinc_) {
        this->increaseRegularization();
        if (this->preg_ == this->reg_max_) {
          return false;
        }
      }
      this->stoppingCriteria();
      for (const std::shared_ptr<crocoddyl::CallbackAbstract>& callback : this->callbacks_) {
        (*callback)(*this);
      }
      if (this->was_feasible_ && this->stop_ < this->th_stop_) {
        return true;
      }
    }
    return false;
  }

  std::size_t get_paired_searches() const { return paired_searches_; }
  bool get_twin_ready() const { return twin_.ready(); }

 private:
  static constexpr bool kClampControls = std::is_base_of<crocoddyl::SolverBoxFDDP, Solver>::value;

  // At the end of a solve (a return, or an exception from a callback): stop the twin's maker, and give
  // the problem its own datas back, computed at the final iterate. Each set of datas then stays with
  // the thread (and so the malloc arena) that made it: when a rebuild replaced datas that had come
  // from the twin, the new ones were faulted in afresh (ergoCub's rebuild took 3.1 s instead of 0.5 s;
  // measured).
  struct EndOfSolve {
    HostRiccati& solver;
    ~EndOfSolve() {
      solver.twin_.stop();
      if (solver.datas_swapped_) {
        try {
          solver.swapDatasWithTwin();
          solver.problem_->calc(solver.xs_, solver.us_);
        } catch (std::exception&) {   // (not thrown by these; a destructor must not throw)
        }
      }
    }
  };

  // One rollout at `steplength` into (xs_try, us_try), with the action datas `datas` (T running, then
  // the terminal one): SolverFDDP::forwardPass, with SolverBoxFDDP's clamping of the controls. Returns
  // the cost, or NaN where Crocoddyl's throws (a non-finite cost or state, an invalid step length).
  double rollout(const double steplength, ActionDatas& datas, std::vector<Eigen::VectorXd>& xs_try,
                 std::vector<Eigen::VectorXd>& us_try, std::vector<Eigen::VectorXd>& dx) const {
    if (steplength > 1. || steplength < 0.) {
      return NAN;
    }
    const std::size_t T = this->problem_->get_T();
    const std::vector<std::shared_ptr<ActionModelAbstract>>& models = this->problem_->get_runningModels();
    const bool follow = this->is_feasible_ || steplength == 1;   // else the rollout keeps a share of the gaps
    double cost = 0.;
    Eigen::VectorXd xnext = this->problem_->get_x0();
    for (std::size_t t = 0; t < T; ++t) {
      const std::shared_ptr<ActionModelAbstract>& m = models[t];
      const std::shared_ptr<ActionDataAbstract>& d = datas[t];
      if (follow) {
        xs_try[t] = xnext;
      } else {
        m->get_state()->integrate(xnext, this->fs_[t] * (steplength - 1), xs_try[t]);
      }
      m->get_state()->diff(this->xs_[t], xs_try[t], dx[t]);
      if (m->get_nu() != 0) {
        us_try[t].noalias() = this->us_[t] - this->k_[t] * steplength - this->K_[t] * dx[t];
        if (kClampControls && m->get_has_control_limits()) {
          us_try[t] = us_try[t].cwiseMax(m->get_u_lb()).cwiseMin(m->get_u_ub());
        }
        m->calc(d, xs_try[t], us_try[t]);
      } else {
        m->calc(d, xs_try[t]);
      }
      xnext = d->xnext;
      cost += d->cost;
      if (crocoddyl::raiseIfNaN(cost) || crocoddyl::raiseIfNaN(xnext.template lpNorm<Eigen::Infinity>())) {
        return NAN;
      }
    }
    const std::shared_ptr<ActionModelAbstract>& m = this->problem_->get_terminalModel();
    if (follow) {
      xs_try.back() = xnext;
    } else {
      m->get_state()->integrate(xnext, this->fs_.back() * (steplength - 1), xs_try.back());
    }
    m->calc(datas.back(), xs_try.back());
    cost += datas.back()->cost;
    return crocoddyl::raiseIfNaN(cost) ? NAN : cost;
  }

  // The problem's action datas, T running then the terminal one
  ActionDatas problemDatas() const {
    ActionDatas datas = this->problem_->get_runningDatas();
    datas.push_back(this->problem_->get_terminalData());
    return datas;
  }

  // The step lengths alphas_[i] and alphas_[i + 1] rolled out side by side: the first into the
  // solver's own trajectories with the problem's datas, the second into the twin's. Their costs.
  std::pair<double, double> rolloutPair(const std::size_t i) {
    ActionDatas datas = problemDatas();
    const bool pair = i + 1 < this->alphas_.size();
    double costs[2] = {NAN, NAN};
#pragma omp parallel num_threads(pair ? 2 : 1)
    {
      const int which = omp_get_thread_num();
      try {
        if (which == 0) {
          costs[0] = rollout(this->alphas_[i], datas, this->xs_try_, this->us_try_, this->dx_);
        } else {
          costs[1] = rollout(this->alphas_[i + 1], twin_.datas(), xs_twin_, us_twin_, dx_twin_);
        }
      } catch (std::exception&) {   // as Crocoddyl's line search: a failed step, try the next
        costs[which] = NAN;
      }
    }
    return {costs[0], costs[1]};
  }

  // Crocoddyl's acceptance test of the step length `steplength`, whose rollout is in xs_try_, us_try_
  // and cost `cost_try` (NaN: the rollout failed)
  bool accepts(const double steplength, const double cost_try) {
    this->steplength_ = steplength;
    if (std::isnan(cost_try)) {
      return false;
    }
    this->cost_try_ = cost_try;
    this->dV_ = this->cost_ - this->cost_try_;
    this->expectedImprovement();
    this->dVexp_ = steplength * (this->d_[0] + 0.5 * steplength * this->d_[1]);
    if (this->dVexp_ >= 0) {   // descent direction
      return std::abs(this->d_[0]) < this->th_grad_ || this->dV_ > this->th_acceptstep_ * this->dVexp_;
    }
    // reducing the gaps, allowing a small increase of the cost
    return !this->is_feasible_ && this->dV_ > this->th_acceptnegstep_ * this->dVexp_;
  }

  void takeStep() {
    this->was_feasible_ = this->is_feasible_;
    this->setCandidate(this->xs_try_, this->us_try_, this->was_feasible_ || this->steplength_ == 1);
    this->cost_ = this->cost_try_;
  }

  void swapTrialWithTwin() {
    std::swap(this->xs_try_, xs_twin_);
    std::swap(this->us_try_, us_twin_);
  }

  // The twin's datas (holding its rollout) into the problem, the problem's into the twin
  void swapDatasWithTwin() {
    const std::size_t T = this->problem_->get_T();
    ActionDatas own = problemDatas();
    for (std::size_t t = 0; t < T; ++t) {
      this->problem_->updateNode(t, this->problem_->get_runningModels()[t], twin_.datas()[t]);
    }
    this->problem_->updateNode(T, this->problem_->get_terminalModel(), twin_.datas()[T]);
    twin_.datas().swap(own);
    datas_swapped_ = !datas_swapped_;
  }

  // Crocoddyl's loop over the step lengths (until the twin is ready), with the same rollout code.
  // Returns whether a step was taken (then the derivatives must be recomputed).
  bool lineSearchInTurn() {
    ActionDatas datas = problemDatas();
    for (const double steplength : this->alphas_) {
      double cost = NAN;
      try {
        cost = rollout(steplength, datas, this->xs_try_, this->us_try_, this->dx_);
      } catch (std::exception&) {   // as Crocoddyl's line search: a failed step, try the next
      }
      if (accepts(steplength, cost)) {
        takeStep();
        return true;
      }
    }
    return false;
  }

  // The same, two step lengths at a time
  bool lineSearchInPairs() {
    for (std::size_t i = 0; i < this->alphas_.size(); i += 2) {
      const std::pair<double, double> costs = rolloutPair(i);
      if (accepts(this->alphas_[i], costs.first)) {
        takeStep();
        return true;
      }
      if (i + 1 == this->alphas_.size()) {
        break;
      }
      swapTrialWithTwin();   // (expectedImprovement reads the trial in xs_try_)
      if (accepts(this->alphas_[i + 1], costs.second)) {
        swapDatasWithTwin();
        takeStep();
        return true;
      }
      swapTrialWithTwin();
    }
    return false;
  }

  TwinDatas twin_;
  bool datas_swapped_ = false;        // the problem holds the twin's datas, and the twin the problem's
  std::size_t paired_searches_ = 0;   // of the last solve's iterations, those that searched in pairs
  std::vector<Eigen::VectorXd> xs_twin_, us_twin_, dx_twin_;   // the twin's trajectories (and scratch)
};

typedef HostRiccati<crocoddyl::SolverFDDP> SolverFDDP;
typedef HostRiccati<crocoddyl::SolverBoxFDDP> SolverBoxFDDP;

}  // namespace mcplan

// Crocoddyl binds `solve` through generated overload stubs that call SolverFDDP::solve by its
// qualified name (not virtually), so the classes bind their own, with Crocoddyl's defaults.
template <class Solver>
bool solve(Solver& self, const std::vector<Eigen::VectorXd>& init_xs, const std::vector<Eigen::VectorXd>& init_us,
           const std::size_t maxiter, const bool is_feasible, const double init_reg) {
  return self.solve(init_xs, init_us, maxiter, is_feasible, init_reg);
}

// The addresses of a problem's action datas (T running, then the terminal one): which objects the
// problem holds. (Python's id() of `problem.runningDatas` items names short-lived wrappers, not datas.)
bp::list data_addresses(const mcplan::ShootingProblem& problem) {
  bp::list addresses;
  for (const std::shared_ptr<mcplan::ActionDataAbstract>& data : problem.get_runningDatas()) {
    addresses.append(reinterpret_cast<std::uintptr_t>(data.get()));
  }
  addresses.append(reinterpret_cast<std::uintptr_t>(problem.get_terminalData().get()));
  return addresses;
}

template <class Solver, class Base>
void bind(const char* name, const char* doc) {
  bp::class_<Solver, bp::bases<Base>, boost::noncopyable>(
      name, doc, bp::init<std::shared_ptr<mcplan::ShootingProblem>>(bp::args("self", "problem")))
      .def("solve", &solve<Solver>,
           (bp::arg("self"), bp::arg("init_xs") = bp::list(), bp::arg("init_us") = bp::list(), bp::arg("maxiter") = 100,
            bp::arg("is_feasible") = false, bp::arg("init_reg") = NAN),
           "Crocoddyl's solve, with the line search in pairs when the problem's nthreads >= 2 (see _riccati.cpp).")
      .def("set_step_lengths", &Solver::set_step_lengths, bp::args("self", "steps"),
           "The line search's step lengths, longest first, each in (0, 1] (alphas, without Crocoddyl's warning).")
      .add_property("paired_line_searches", &Solver::get_paired_searches,
                    "Of the last solve's iterations, those whose line search tried the step lengths in pairs.")
      .add_property("twin_ready", &Solver::get_twin_ready,
                    "Whether the second set of action datas was made, for the models of the last solve.");
}

BOOST_PYTHON_MODULE(_riccati) {
  bp::import("crocoddyl");
  bp::def("data_addresses", &data_addresses, bp::args("problem"),
          "The addresses of the problem's action datas, running then terminal (identity, not Python ids).");
  bind<mcplan::SolverFDDP, crocoddyl::SolverFDDP>(
      "SolverFDDP", "crocoddyl.SolverFDDP with its backward pass compiled for this CPU and its line search in pairs.");
  bind<mcplan::SolverBoxFDDP, crocoddyl::SolverBoxFDDP>(
      "SolverBoxFDDP",
      "crocoddyl.SolverBoxFDDP with its backward pass compiled for this CPU and its line search in pairs.");
}
