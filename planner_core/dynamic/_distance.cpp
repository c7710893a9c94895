// Signed coal distances between robot shapes and fixed obstacles, as a compiled Crocoddyl residual.
//
// One scalar per (robot shape, obstacle) pair: the signed distance d (m), negative when they overlap.
// The robot shape moves with its Pinocchio joint (placement jMs in the joint frame); obstacles are
// fixed in the world. The Jacobian row is -n^T J_p: n is the unit normal from the robot's witness
// point p towards the obstacle and J_p the world-frame linear Jacobian of p moving with its joint
// (LOCAL_WORLD_ALIGNED joint Jacobian shifted to p). Only the q part of Rx is non-zero.
//
// Pairs that are surely far skip coal: with `exact_below` (m), a pair whose cheap lower bound (the
// distance from the shape's bounding sphere to the obstacle's world box) exceeds exact_below gets that
// bound as its value and a zero Jacobian row. A barrier that acts only below exact_below (the dynamic
// stage passes its collision margin) then sees the same cost and derivatives as with exact distances,
// at about half the pairs' GJK calls on the knee-knocker crossings (measured). `distances` is exact
// unless given its own exact_below.
//
// The action models that own this residual run pinocchio::computeAllTerms before the costs, so
// data.oMi and data.J are current when calc and calcDiff are called (as for Crocoddyl's own frame
// residuals).
//
// Between knots: with `lookback` h > 0 (s) the distances are those at the configuration
// q_h = q ⊕ (-h v) instead of q, x = (q, v). With the dynamic stage's symplectic Euler,
// q[k] = q[k-1] ⊕ v[k] dt, so at knot k and h = s dt that is the configuration a fraction s of the
// interval before the knot: the barrier then holds along the motion, not only at the knots. Its
// kinematics are computed here, in a scratch pinocchio::Data of the calling thread, and its Jacobian
// is the one at q_h times d q_h / d x (pinocchio::dIntegrate): non-zero in both the q and v parts. Written in C++ because the same residual in Python cost 0.5-0.7 s per FDDP iteration on
// the G1 knee-knocker crossing (measured), more than the rest of the solver.

#include "_residual.hpp"

#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/kinematics.hpp>

#include <coal/collision_data.h>
#include <coal/distance.h>

#include <limits>
#include <memory>
#include <vector>

namespace bp = boost::python;

namespace mcplan {


struct RobotShape {
  pinocchio::JointIndex joint;
  pinocchio::SE3 placement;  // shape frame in its joint frame
  std::shared_ptr<coal::CollisionGeometry> geometry;
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();  // bounding sphere, shape frame (set by the residual)
  double radius = 0.0;
};

struct Pair {
  std::size_t shape;
  std::size_t obstacle;
};

class ResidualModelShapeDistance;

struct ResidualDataShapeDistance : public ResidualDataAbstract {
  ResidualDataShapeDistance(ResidualModelShapeDistance* model, DataCollectorAbstract* collector);

  pinocchio::DataTpl<double>* pinocchio;
  Eigen::Matrix<double, Eigen::Dynamic, 3> points;   // witness point on the robot, world frame
  Eigen::Matrix<double, Eigen::Dynamic, 3> normals;  // unit normal robot -> obstacle, world frame
  Matrix6x jacobian;                                 // scratch: one joint's Jacobian
  coal::DistanceResult result;
  Eigen::VectorXd q_back;                            // lookback > 0: the configuration q ⊕ (-h v)
  Eigen::MatrixXd rows;                              // lookback > 0: the rows at q_back (tangent there)
  Eigen::MatrixXd dq_dq, dq_dv;                      // lookback > 0: d q_back / d q and / d v
};

class ResidualModelShapeDistance : public ResidualModelAbstract {
 public:
  EIGEN_MAKE_ALIGNED_OPERATOR_NEW

  ResidualModelShapeDistance(std::shared_ptr<StateMultibody> state, std::size_t nu,
                             std::vector<RobotShape> shapes,
                             std::vector<std::shared_ptr<coal::CollisionGeometry>> obstacles,
                             std::vector<Pair> pairs, double exact_below, double lookback)
      : ResidualModelAbstract(state, pairs.size(), nu, true, lookback > 0.0, false),
        model_(state->get_pinocchio()),
        shapes_(std::move(shapes)),
        obstacles_(std::move(obstacles)),
        pairs_(std::move(pairs)),
        exact_below_(exact_below),
        lookback_(lookback) {
    if (!(lookback >= 0.0)) throw std::invalid_argument("ResidualModelShapeDistance: lookback must be >= 0 (s)");
    for (const Pair& pair : pairs_) {
      if (pair.shape >= shapes_.size() || pair.obstacle >= obstacles_.size()) {
        throw std::invalid_argument("ResidualModelShapeDistance: pair index out of range");
      }
    }
    for (const RobotShape& shape : shapes_) {
      if (shape.joint >= static_cast<pinocchio::JointIndex>(model_->njoints)) {
        throw std::invalid_argument("ResidualModelShapeDistance: joint index out of range");
      }
      if (!shape.geometry) throw std::invalid_argument("ResidualModelShapeDistance: empty robot geometry");
    }
    for (const auto& obstacle : obstacles_) {
      if (!obstacle) throw std::invalid_argument("ResidualModelShapeDistance: empty obstacle geometry");
    }
    for (RobotShape& shape : shapes_) {  // coal's local box: its centre and half diagonal bound the shape
      shape.geometry->computeLocalAABB();
      shape.centre = shape.geometry->aabb_center;
      shape.radius = shape.geometry->aabb_radius;
    }
    for (const auto& obstacle : obstacles_) {
      obstacle->computeLocalAABB();
      boxes_.push_back(obstacle->aabb_local);
    }
  }

  void calc(const std::shared_ptr<ResidualDataAbstract>& data, const Eigen::Ref<const Eigen::VectorXd>& x,
            const Eigen::Ref<const Eigen::VectorXd>&) override {
    ResidualDataShapeDistance* d = static_cast<ResidualDataShapeDistance*>(data.get());
    const pinocchio::DataTpl<double>* kinematics = d->pinocchio;
    if (lookback_ > 0.0) {
      pinocchio::DataTpl<double>& scratch = scratch_data();
      pinocchio::integrate(*model_, x.head(model_->nq), -lookback_ * x.tail(model_->nv), d->q_back);
      pinocchio::forwardKinematics(*model_, scratch, d->q_back);
      kinematics = &scratch;
    }
    for (std::size_t i = 0; i < pairs_.size(); ++i) {
      const double bound = lower_bound(i, kinematics->oMi);
      if (bound > exact_below_) {  // surely beyond the barrier: no coal call, no gradient
        d->r[i] = bound;
        d->normals.row(i).setZero();
        continue;
      }
      d->r[i] = pair_distance(i, kinematics->oMi, d->result);
      const Eigen::Vector3d p1 = d->result.nearest_points[0];
      Eigen::Vector3d normal = d->result.normal;
      double norm = normal.norm();
      if (norm < 1e-12) {  // no normal from coal: use the witness points, else straight up
        normal = d->result.nearest_points[1] - p1;
        norm = normal.norm();
        if (norm < 1e-12) {
          normal = Eigen::Vector3d::UnitZ();
          norm = 1.0;
        }
      }
      d->points.row(i) = p1.transpose();
      d->normals.row(i) = (normal / norm).transpose();
    }
  }

  /// Every pair's signed distance (m) at the joint placements of `data` (for choosing pairs); a pair
  /// whose lower bound exceeds `exact_below` (m) gets the bound instead (the default, inf: none does).
  bp::list distances(const pinocchio::DataTpl<double>& data, double exact_below) const {
    bp::list out;
    coal::DistanceResult result;
    for (std::size_t i = 0; i < pairs_.size(); ++i) {
      const double bound = lower_bound(i, data.oMi);
      out.append(bound > exact_below ? bound : pair_distance(i, data.oMi, result));
    }
    return out;
  }

  void calc(const std::shared_ptr<ResidualDataAbstract>& data, const Eigen::Ref<const Eigen::VectorXd>& x) override {
    calc(data, x, unone_);
  }

  void calcDiff(const std::shared_ptr<ResidualDataAbstract>& data, const Eigen::Ref<const Eigen::VectorXd>& x,
                const Eigen::Ref<const Eigen::VectorXd>&) override {
    ResidualDataShapeDistance* d = static_cast<ResidualDataShapeDistance*>(data.get());
    const Eigen::Index nv = model_->nv;
    d->Rx.setZero();
    if (lookback_ == 0.0) {
      distance_rows(*d->pinocchio, *d, d->Rx.leftCols(nv));
      return;
    }
    // the configuration calc used (recomputed: the scratch data is shared by every node of the thread)
    pinocchio::DataTpl<double>& scratch = scratch_data();
    pinocchio::integrate(*model_, x.head(model_->nq), -lookback_ * x.tail(model_->nv), d->q_back);
    pinocchio::computeJointJacobians(*model_, scratch, d->q_back);
    d->rows.setZero();
    distance_rows(scratch, *d, d->rows);
    pinocchio::dIntegrate(*model_, x.head(model_->nq), -lookback_ * x.tail(model_->nv), d->dq_dq, pinocchio::ARG0);
    pinocchio::dIntegrate(*model_, x.head(model_->nq), -lookback_ * x.tail(model_->nv), d->dq_dv, pinocchio::ARG1);
    d->Rx.leftCols(nv).noalias() = d->rows * d->dq_dq;
    d->Rx.rightCols(nv).noalias() = -lookback_ * (d->rows * d->dq_dv);
  }

  void calcDiff(const std::shared_ptr<ResidualDataAbstract>& data, const Eigen::Ref<const Eigen::VectorXd>& x) override {
    calcDiff(data, x, unone_);
  }

  std::shared_ptr<ResidualDataAbstract> createData(DataCollectorAbstract* const collector) override {
    return std::allocate_shared<ResidualDataShapeDistance>(Eigen::aligned_allocator<ResidualDataShapeDistance>(), this,
                                                           collector);
  }

  void print(std::ostream& os) const override {
    os << "ResidualModelShapeDistance {pairs=" << pairs_.size() << "}";
  }

  std::size_t pair_count() const { return pairs_.size(); }
  double lookback() const { return lookback_; }

 private:
  /// Each pair's row d(distance)/dq at the placements and joint Jacobians of `kinematics`, from the
  /// witness points and normals of calc; rows of pairs beyond exact_below stay as they are (zero).
  template <typename Rows>
  void distance_rows(const pinocchio::DataTpl<double>& kinematics, ResidualDataShapeDistance& d, Rows&& rows) const {
    for (std::size_t i = 0; i < pairs_.size(); ++i) {
      const Eigen::Vector3d n = d.normals.row(i).transpose();
      if (n.isZero()) continue;  // a pair beyond exact_below (calc)
      const RobotShape& shape = shapes_[pairs_[i].shape];
      d.jacobian.setZero();
      pinocchio::getJointJacobian(*model_, kinematics, shape.joint, pinocchio::LOCAL_WORLD_ALIGNED, d.jacobian);
      const Eigen::Vector3d r = d.points.row(i).transpose() - kinematics.oMi[shape.joint].translation();
      // point velocity = v_joint + w x r  =>  n . (v + w x r) = n . v + (r x n) . w
      const Eigen::Vector3d rxn = r.cross(n);
      rows.row(i) = -(n.transpose() * d.jacobian.topRows<3>() + rxn.transpose() * d.jacobian.bottomRows<3>());
    }
  }

  /// A pinocchio::Data of this residual's model for the calling thread (lookback > 0), made on first
  /// use and again only when the thread meets another model. One per thread rather than one per node:
  /// a pinocchio::Data is ~1.7 MB here, and a node's calc and calcDiff each recompute what they read.
  pinocchio::DataTpl<double>& scratch_data() const {
    struct Scratch {
      std::weak_ptr<pinocchio::ModelTpl<double>> model;   // keeps its control block: no address reuse
      std::unique_ptr<pinocchio::DataTpl<double>> data;
    };
    thread_local Scratch scratch;
    const bool same = !scratch.model.owner_before(model_) && !model_.owner_before(scratch.model) && scratch.data;
    if (!same) {
      scratch.model = model_;
      scratch.data = std::make_unique<pinocchio::DataTpl<double>>(*model_);
    }
    return *scratch.data;
  }

  /// A lower bound (m) of pair i's distance: from the shape's bounding sphere to the obstacle's box.
  template <typename Placements>
  double lower_bound(std::size_t i, const Placements& oMi) const {
    const RobotShape& shape = shapes_[pairs_[i].shape];
    const Eigen::Vector3d centre = oMi[shape.joint].act(shape.placement.act(shape.centre));
    const coal::AABB& box = boxes_[pairs_[i].obstacle];
    const Eigen::Vector3d outside = (box.min_ - centre).cwiseMax(centre - box.max_).cwiseMax(0.0);
    return outside.norm() - shape.radius;
  }

  template <typename Placements>
  double pair_distance(std::size_t i, const Placements& oMi, coal::DistanceResult& result) const {
    const RobotShape& shape = shapes_[pairs_[i].shape];
    const pinocchio::SE3 oMs = oMi[shape.joint] * shape.placement;
    const coal::Transform3s transform(oMs.rotation(), oMs.translation());
    result.clear();
    return coal::distance(shape.geometry.get(), transform, obstacles_[pairs_[i].obstacle].get(), identity_, request_,
                          result);
  }

  std::shared_ptr<pinocchio::ModelTpl<double>> model_;
  std::vector<RobotShape> shapes_;
  std::vector<std::shared_ptr<coal::CollisionGeometry>> obstacles_;
  std::vector<Pair> pairs_;
  double exact_below_;
  double lookback_;                // s: the distances are those at q ⊕ (-lookback v) (0: at q)
  std::vector<coal::AABB> boxes_;  // obstacles' world boxes
  coal::DistanceRequest request_;
  coal::Transform3s identity_;
};

ResidualDataShapeDistance::ResidualDataShapeDistance(ResidualModelShapeDistance* model,
                                                     DataCollectorAbstract* collector)
    : ResidualDataAbstract(model, collector),
      points(model->get_nr(), 3),
      normals(model->get_nr(), 3),
      jacobian(6, model->get_state()->get_nv()) {
  pinocchio = multibody_data(shared, "ResidualModelShapeDistance");
  points.setZero();
  normals.setZero();
  jacobian.setZero();
  if (model->lookback() > 0.0) {
    const Eigen::Index nq = model->get_state()->get_nq(), nv = model->get_state()->get_nv();
    q_back = Eigen::VectorXd::Zero(nq);
    rows = Eigen::MatrixXd::Zero(model->get_nr(), nv);
    dq_dq = Eigen::MatrixXd::Zero(nv, nv);
    dq_dv = Eigen::MatrixXd::Zero(nv, nv);
  }
}

// Python: ShapeDistanceResidual(state, nu, shapes, obstacles, pairs, exact_below) with
//   shapes      = [(joint index, pinocchio.SE3 placement in the joint frame, coal geometry), ...]
//   obstacles   = [coal geometry in world coordinates, ...]
//   pairs       = [(shape index, obstacle index), ...]
//   exact_below = distance (m) above which a pair surely beyond it is bounded, not computed (inf: never)
//   lookback    = h (s): the distances at q ⊕ (-h v) (0: at q)
std::shared_ptr<ResidualModelShapeDistance> make_residual(std::shared_ptr<StateMultibody> state, std::size_t nu,
                                                          bp::object shapes, bp::object obstacles, bp::object pairs,
                                                          double exact_below, double lookback) {
  std::vector<RobotShape> robot_shapes;
  for (bp::ssize_t i = 0; i < bp::len(shapes); ++i) {
    bp::object item = shapes[i];
    RobotShape shape;
    shape.joint = bp::extract<pinocchio::JointIndex>(item[0]);
    shape.placement = bp::extract<pinocchio::SE3>(item[1]);
    shape.geometry = bp::extract<std::shared_ptr<coal::CollisionGeometry>>(item[2]);
    robot_shapes.push_back(shape);
  }
  std::vector<std::shared_ptr<coal::CollisionGeometry>> obstacle_geometries;
  for (bp::ssize_t i = 0; i < bp::len(obstacles); ++i) {
    obstacle_geometries.push_back(bp::extract<std::shared_ptr<coal::CollisionGeometry>>(obstacles[i]));
  }
  std::vector<Pair> index_pairs;
  for (bp::ssize_t i = 0; i < bp::len(pairs); ++i) {
    bp::object item = pairs[i];
    index_pairs.push_back(Pair{bp::extract<std::size_t>(item[0]), bp::extract<std::size_t>(item[1])});
  }
  return std::make_shared<ResidualModelShapeDistance>(state, nu, std::move(robot_shapes), std::move(obstacle_geometries),
                                                      std::move(index_pairs), exact_below, lookback);
}

}  // namespace mcplan

BOOST_PYTHON_MODULE(_distance) {
  bp::import("pinocchio");
  bp::import("coal");
  bp::import("crocoddyl");
  bp::register_ptr_to_python<std::shared_ptr<mcplan::ResidualModelShapeDistance>>();
  bp::class_<mcplan::ResidualModelShapeDistance, bp::bases<mcplan::ResidualModelAbstract>, boost::noncopyable>(
      "ShapeDistanceResidual",
      "Signed coal distances (m) between robot shapes and fixed obstacles, one per pair (compiled).", bp::no_init)
      .def("__init__", bp::make_constructor(&mcplan::make_residual, bp::default_call_policies(),
                                            bp::args("state", "nu", "shapes", "obstacles", "pairs", "exact_below",
                                                     "lookback")))
      .add_property("pair_count", &mcplan::ResidualModelShapeDistance::pair_count)
      .add_property("lookback", &mcplan::ResidualModelShapeDistance::lookback,
                    "h (s): the distances are those at q ⊕ (-h v), x = (q, v) (0: at q).")
      .def("distances", &mcplan::ResidualModelShapeDistance::distances,
           (bp::arg("self"), bp::arg("data"), bp::arg("exact_below") = std::numeric_limits<double>::infinity()),
           "Signed distance (m) of every pair at the joint placements of a pinocchio.Data (after forwardKinematics); "
           "a pair whose cheap lower bound exceeds exact_below (m) gets that bound instead.");
}
