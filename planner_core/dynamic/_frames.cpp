// The world positions of several frames, stacked, as one compiled Crocoddyl residual.
//
// r = [p_1 - ref_1; ...; p_k - ref_k] (m, world frame), 3 rows per frame; Rx's q columns are the
// frames' world-aligned linear Jacobians (its v columns are zero). The same numbers as k
// crocoddyl.ResidualModelFrameTranslation, but one cost instead of k: Crocoddyl's CostModelSum zeroes,
// fills and adds dense nx x nx Hessians per cost and knot, which was about half of calcDiff on the
// knee-knocker crossings (measured). The tracking and the region-box barrier of the dynamic stage each
// use one per knot, the per-frame weights and bounds going into the activation (both are now terms of
// the knot's CostStack, _stack.cpp, which sums all its residual costs as one).
//
// The action models that own it run computeAllTerms before the costs, so the joint placements and
// data.J are current; calc updates the frames' own placements (as Crocoddyl's frame residuals do), and
// calcDiff follows a calc at the same state.

#include "_residual.hpp"

#include <pinocchio/algorithm/frames.hpp>

#include <memory>
#include <vector>

namespace bp = boost::python;

namespace mcplan {

class ResidualModelFrameTranslations;

struct ResidualDataFrameTranslations : public ResidualDataAbstract {
  ResidualDataFrameTranslations(ResidualModelFrameTranslations* model, DataCollectorAbstract* collector);

  pinocchio::DataTpl<double>* pinocchio;
  Matrix6x jacobian;  // scratch: one frame's Jacobian
};

class ResidualModelFrameTranslations : public ResidualModelAbstract {
 public:
  EIGEN_MAKE_ALIGNED_OPERATOR_NEW

  ResidualModelFrameTranslations(std::shared_ptr<StateMultibody> state, std::size_t nu,
                                 std::vector<pinocchio::FrameIndex> frames, const Eigen::VectorXd& references)
      : ResidualModelAbstract(state, 3 * frames.size(), nu, true, false, false),
        model_(state->get_pinocchio()),
        frames_(std::move(frames)),
        references_(references) {
    if (references_.size() != static_cast<Eigen::Index>(3 * frames_.size())) {
      throw std::invalid_argument("FrameTranslationsResidual: references must hold 3 numbers per frame");
    }
    for (const pinocchio::FrameIndex id : frames_) {
      if (id >= model_->frames.size()) throw std::invalid_argument("FrameTranslationsResidual: frame index out of range");
    }
  }

  void calc(const std::shared_ptr<ResidualDataAbstract>& data, const Eigen::Ref<const Eigen::VectorXd>&,
            const Eigen::Ref<const Eigen::VectorXd>&) override {
    ResidualDataFrameTranslations* d = static_cast<ResidualDataFrameTranslations*>(data.get());
    for (std::size_t i = 0; i < frames_.size(); ++i) {
      const pinocchio::SE3& oMf = pinocchio::updateFramePlacement(*model_, *d->pinocchio, frames_[i]);
      d->r.segment<3>(3 * i) = oMf.translation() - references_.segment<3>(3 * i);
    }
  }

  void calc(const std::shared_ptr<ResidualDataAbstract>& data, const Eigen::Ref<const Eigen::VectorXd>& x) override {
    calc(data, x, unone_);
  }

  void calcDiff(const std::shared_ptr<ResidualDataAbstract>& data, const Eigen::Ref<const Eigen::VectorXd>&,
                const Eigen::Ref<const Eigen::VectorXd>&) override {
    ResidualDataFrameTranslations* d = static_cast<ResidualDataFrameTranslations*>(data.get());
    const Eigen::Index nv = model_->nv;
    for (std::size_t i = 0; i < frames_.size(); ++i) {
      d->jacobian.setZero();
      pinocchio::getFrameJacobian(*model_, *d->pinocchio, frames_[i], pinocchio::LOCAL_WORLD_ALIGNED, d->jacobian);
      d->Rx.block(3 * i, 0, 3, nv) = d->jacobian.topRows<3>();
    }
  }

  void calcDiff(const std::shared_ptr<ResidualDataAbstract>& data, const Eigen::Ref<const Eigen::VectorXd>& x) override {
    calcDiff(data, x, unone_);
  }

  std::shared_ptr<ResidualDataAbstract> createData(DataCollectorAbstract* const collector) override {
    return std::allocate_shared<ResidualDataFrameTranslations>(Eigen::aligned_allocator<ResidualDataFrameTranslations>(),
                                                               this, collector);
  }

  void print(std::ostream& os) const override { os << "ResidualModelFrameTranslations {frames=" << frames_.size() << "}"; }

 private:
  std::shared_ptr<pinocchio::ModelTpl<double>> model_;
  std::vector<pinocchio::FrameIndex> frames_;
  Eigen::VectorXd references_;
};

ResidualDataFrameTranslations::ResidualDataFrameTranslations(ResidualModelFrameTranslations* model,
                                                             DataCollectorAbstract* collector)
    : ResidualDataAbstract(model, collector), jacobian(6, model->get_state()->get_nv()) {
  pinocchio = multibody_data(shared, "FrameTranslationsResidual");
  jacobian.setZero();
  Rx.setZero();  // only the q columns are written
}

// Python: FrameTranslationsResidual(state, nu, frames, references): frames = [model frame id, ...],
// references = the 3 k target coordinates (m, world), frame by frame.
std::shared_ptr<ResidualModelFrameTranslations> make_residual(std::shared_ptr<StateMultibody> state, std::size_t nu,
                                                              bp::object frames, const Eigen::VectorXd& references) {
  std::vector<pinocchio::FrameIndex> ids;
  for (bp::ssize_t i = 0; i < bp::len(frames); ++i) ids.push_back(bp::extract<pinocchio::FrameIndex>(frames[i]));
  return std::make_shared<ResidualModelFrameTranslations>(state, nu, std::move(ids), references);
}

}  // namespace mcplan

BOOST_PYTHON_MODULE(_frames) {
  bp::import("pinocchio");
  bp::import("crocoddyl");
  bp::register_ptr_to_python<std::shared_ptr<mcplan::ResidualModelFrameTranslations>>();
  bp::class_<mcplan::ResidualModelFrameTranslations, bp::bases<mcplan::ResidualModelAbstract>, boost::noncopyable>(
      "FrameTranslationsResidual", "World positions (m) of several frames minus their references, stacked (compiled).",
      bp::no_init)
      .def("__init__", bp::make_constructor(&mcplan::make_residual, bp::default_call_policies(),
                                            bp::args("state", "nu", "frames", "references")));
}
