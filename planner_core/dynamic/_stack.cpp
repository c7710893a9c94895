// Several residual costs as one compiled Crocoddyl cost, whose Gauss-Newton Hessian is one product.
//
// cost = sum_i w_i a_i(r_i(x, u)) over terms i = (name, residual r_i, activation a_i, weight w_i), as
// crocoddyl.CostModelSum of CostModelResidual terms computes it, and with the same derivatives:
// L_x = sum_i w_i R_i^T a_i'(r_i), L_xx = sum_i w_i R_i^T diag(a_i''(r_i)) R_i (R_i = [R_x R_u] of term
// i; the activations' Hessians are diagonal, as Crocoddyl's Gauss-Newton step also takes them). Per
// term, CostModelSum computes its Hessian with small dense products (nr_i rows) into nx x nx matrices
// of its own, then zeroes and adds them: on ergoCub's knee-knocker crossing that was half of calcDiff,
// 127 of 251 ms per pass over the knots (measured, one thread). Here the terms' rows, scaled by
// sqrt(w_i a_i''), are stacked into R = [R_x R_u] once, and L_xx, L_xu, L_uu come from R^T R, in three
// products compiled for the CPU (setup.py: AVX2 and FMA where the building machine has them).
//
// The dynamic stage stacks every node's residual costs except the state and control regularisation
// (Crocoddyl's state and control residuals exploit their own Jacobians' structure). A term's weight can
// be read and changed by name (the warm-up scales the contact barriers).

#include "_residual.hpp"

#include <crocoddyl/core/activation-base.hpp>
#include <crocoddyl/core/cost-base.hpp>
#include <crocoddyl/core/costs/residual.hpp>

#include <cmath>
#include <memory>
#include <string>
#include <vector>

namespace bp = boost::python;

namespace mcplan {

typedef crocoddyl::CostModelAbstractTpl<double> CostModelAbstract;
typedef crocoddyl::CostDataAbstractTpl<double> CostDataAbstract;
typedef crocoddyl::CostModelResidualTpl<double> CostModelResidual;
typedef crocoddyl::ActivationModelAbstractTpl<double> ActivationModelAbstract;
typedef crocoddyl::ActivationDataAbstractTpl<double> ActivationDataAbstract;

struct StackTerm {
  std::string name;
  std::shared_ptr<CostModelResidual> cost;   // the residual cost it was made from
  std::shared_ptr<ResidualModelAbstract> residual;
  std::shared_ptr<ActivationModelAbstract> activation;
  double weight;
  Eigen::Index row;   // its first row in the stack
};

class CostModelStack;

struct CostDataStack : public CostDataAbstract {
  CostDataStack(CostModelStack* model, DataCollectorAbstract* collector);

  std::vector<std::shared_ptr<ResidualDataAbstract>> residuals;
  std::vector<std::shared_ptr<ActivationDataAbstract>> activations;
  Eigen::VectorXd scale;   // sqrt(w_i a_i'') per stacked row
  // the stacked, scaled rows are kept in the base residual data's Rx and Ru (nr rows)
};

class CostModelStack : public CostModelAbstract {
 public:
  EIGEN_MAKE_ALIGNED_OPERATOR_NEW

  CostModelStack(std::shared_ptr<StateMultibody> state, std::size_t nu, std::vector<StackTerm> terms)
      : CostModelAbstract(state, rows(terms), nu), terms_(std::move(terms)) {
    Eigen::Index row = 0;
    for (StackTerm& term : terms_) {
      if (term.residual->get_nu() != nu) throw std::invalid_argument("CostStack: term '" + term.name + "' has another nu");
      if (term.activation->get_nr() != term.residual->get_nr()) {
        throw std::invalid_argument("CostStack: term '" + term.name + "': activation and residual sizes differ");
      }
      if (!(term.weight >= 0.0)) throw std::invalid_argument("CostStack: term '" + term.name + "' has a negative weight");
      term.row = row;
      row += static_cast<Eigen::Index>(term.residual->get_nr());
    }
  }

  void calc(const std::shared_ptr<CostDataAbstract>& data, const Eigen::Ref<const Eigen::VectorXd>& x,
            const Eigen::Ref<const Eigen::VectorXd>& u) override {
    CostDataStack* d = static_cast<CostDataStack*>(data.get());
    d->cost = 0.0;
    for (std::size_t i = 0; i < terms_.size(); ++i) {
      terms_[i].residual->calc(d->residuals[i], x, u);
      terms_[i].activation->calc(d->activations[i], d->residuals[i]->r);
      d->cost += terms_[i].weight * d->activations[i]->a_value;
    }
  }

  void calc(const std::shared_ptr<CostDataAbstract>& data, const Eigen::Ref<const Eigen::VectorXd>& x) override {
    CostDataStack* d = static_cast<CostDataStack*>(data.get());
    d->cost = 0.0;
    for (std::size_t i = 0; i < terms_.size(); ++i) {
      terms_[i].residual->calc(d->residuals[i], x);
      terms_[i].activation->calc(d->activations[i], d->residuals[i]->r);
      d->cost += terms_[i].weight * d->activations[i]->a_value;
    }
  }

  void calcDiff(const std::shared_ptr<CostDataAbstract>& data, const Eigen::Ref<const Eigen::VectorXd>& x,
                const Eigen::Ref<const Eigen::VectorXd>& u) override {
    stackRows(data, [&](std::size_t i, const std::shared_ptr<ResidualDataAbstract>& r) {
      terms_[i].residual->calcDiff(r, x, u);
    });
    CostDataStack* d = static_cast<CostDataStack*>(data.get());
    const Eigen::MatrixXd& Rx = d->residual->Rx;
    const Eigen::MatrixXd& Ru = d->residual->Ru;
    d->Lxx.noalias() = Rx.transpose() * Rx;
    if (nu_ != 0) {
      d->Lxu.noalias() = Rx.transpose() * Ru;
      d->Luu.noalias() = Ru.transpose() * Ru;
    }
  }

  void calcDiff(const std::shared_ptr<CostDataAbstract>& data, const Eigen::Ref<const Eigen::VectorXd>& x) override {
    stackRows(data, [&](std::size_t i, const std::shared_ptr<ResidualDataAbstract>& r) {
      terms_[i].residual->calcDiff(r, x);
    });
    CostDataStack* d = static_cast<CostDataStack*>(data.get());
    d->Lxx.noalias() = d->residual->Rx.transpose() * d->residual->Rx;
  }

  std::shared_ptr<CostDataAbstract> createData(DataCollectorAbstract* const collector) override {
    return std::allocate_shared<CostDataStack>(Eigen::aligned_allocator<CostDataStack>(), this, collector);
  }

  void print(std::ostream& os) const override { os << "CostModelStack {terms=" << terms_.size() << "}"; }

  // (Crocoddyl's casts between scalar types: the stack is double only)
  std::shared_ptr<crocoddyl::CostModelBase> cloneAsDouble() const override {
    return std::make_shared<CostModelStack>(*this);
  }
  std::shared_ptr<crocoddyl::CostModelBase> cloneAsFloat() const override {
    throw std::logic_error("CostStack: only double precision");
  }

  const std::vector<StackTerm>& get_terms() const { return terms_; }

  double weight(const std::string& name) const { return term(name).weight; }

  std::shared_ptr<CostModelResidual> cost(const std::string& name) const { return term(name).cost; }

  void set_weight(const std::string& name, const double weight) {
    if (!(weight >= 0.0)) throw std::invalid_argument("CostStack: the weight of '" + name + "' must be >= 0");
    term(name).weight = weight;
  }

 private:
  static std::size_t rows(const std::vector<StackTerm>& terms) {
    std::size_t nr = 0;
    for (const StackTerm& term : terms) nr += term.residual->get_nr();
    return nr;
  }

  StackTerm& term(const std::string& name) {
    for (StackTerm& t : terms_) {
      if (t.name == name) return t;
    }
    throw std::invalid_argument("CostStack: no term named '" + name + "'");
  }
  const StackTerm& term(const std::string& name) const { return const_cast<CostModelStack*>(this)->term(name); }

  // Each term's residual Jacobian (`differentiate`), activation derivatives, its share of the gradient,
  // and its rows scaled by sqrt(w a'') into the stack (the base residual data's Rx, Ru)
  template <class Differentiate>
  void stackRows(const std::shared_ptr<CostDataAbstract>& data, Differentiate differentiate) {
    CostDataStack* d = static_cast<CostDataStack*>(data.get());
    d->Lx.setZero();
    if (nu_ != 0) d->Lu.setZero();
    for (std::size_t i = 0; i < terms_.size(); ++i) {
      const StackTerm& t = terms_[i];
      const std::shared_ptr<ResidualDataAbstract>& r = d->residuals[i];
      const std::shared_ptr<ActivationDataAbstract>& a = d->activations[i];
      const Eigen::Index nr = static_cast<Eigen::Index>(t.residual->get_nr());
      differentiate(i, r);
      t.activation->calcDiff(a, r->r);
      d->Lx.noalias() += t.weight * (r->Rx.transpose() * a->Ar);
      auto scale = d->scale.segment(t.row, nr);
      scale = (t.weight * a->Arr.diagonal()).cwiseMax(0.0).cwiseSqrt();
      d->residual->Rx.middleRows(t.row, nr).noalias() = scale.asDiagonal() * r->Rx;
      if (nu_ != 0) {
        d->Lu.noalias() += t.weight * (r->Ru.transpose() * a->Ar);
        d->residual->Ru.middleRows(t.row, nr).noalias() = scale.asDiagonal() * r->Ru;
      }
    }
  }

  std::vector<StackTerm> terms_;
};

CostDataStack::CostDataStack(CostModelStack* model, DataCollectorAbstract* collector)
    : CostDataAbstract(model, collector), scale(Eigen::VectorXd::Zero(model->get_residual()->get_nr())) {
  for (const StackTerm& term : model->get_terms()) {
    residuals.push_back(term.residual->createData(collector));
    activations.push_back(term.activation->createData());
  }
}

// Python: CostStack(state, nu, terms) with terms = [(name, crocoddyl.CostModelResidual, weight), ...]
std::shared_ptr<CostModelStack> make_stack(std::shared_ptr<StateMultibody> state, std::size_t nu, bp::object terms) {
  std::vector<StackTerm> out;
  for (bp::ssize_t i = 0; i < bp::len(terms); ++i) {
    const bp::object item = terms[i];
    const std::string name = bp::extract<std::string>(item[0]);
    const std::shared_ptr<CostModelResidual> cost = bp::extract<std::shared_ptr<CostModelResidual>>(item[1]);
    out.push_back(StackTerm{name, cost, cost->get_residual(), cost->get_activation(), bp::extract<double>(item[2]), 0});
  }
  return std::make_shared<CostModelStack>(state, nu, std::move(out));
}

bp::list term_names(const CostModelStack& stack) {
  bp::list names;
  for (const StackTerm& term : stack.get_terms()) names.append(term.name);
  return names;
}

}  // namespace mcplan

BOOST_PYTHON_MODULE(_stack) {
  bp::import("crocoddyl");
  bp::register_ptr_to_python<std::shared_ptr<mcplan::CostModelStack>>();
  bp::class_<mcplan::CostModelStack, bp::bases<mcplan::CostModelAbstract>, boost::noncopyable>(
      "CostStack", "Residual costs summed as one, their Gauss-Newton Hessian one product (compiled; see _stack.cpp).",
      bp::no_init)
      .def("__init__", bp::make_constructor(&mcplan::make_stack, bp::default_call_policies(),
                                            bp::args("state", "nu", "terms")))
      .add_property("names", &mcplan::term_names, "The terms' names, in order.")
      .def("weight", &mcplan::CostModelStack::weight, bp::args("self", "name"), "The weight of term `name`.")
      .def("cost", &mcplan::CostModelStack::cost, bp::args("self", "name"), "The residual cost of term `name`.")
      .def("set_weight", &mcplan::CostModelStack::set_weight, bp::args("self", "name", "weight"),
           "Set the weight of term `name` (>= 0).");
}
