// The damped Gauss-Newton inverse kinematics of planner_core.ik, compiled (see ik.py for the method
// and its constants, which the caller passes in). Written in C++ because the same steps in Python took
// ~200 us each, mostly NumPy and binding overhead: 1.0-1.7 s for the dynamic stage's warm start of one
// knee-knocker crossing (376 knots x 15 steps; measured), 10-15 % of the stage's wall time.
//
// follow(model, frames, references, contacts, q_start, q_standing, lower, upper, max_change, settings)
//   frames      F x 3: model frame id, weight, 1 where the frame keeps its standing rotation
//   rotations   3 x 3F: the standing rotation of frame f (world) in columns 3f..3f+2 (where flagged)
//   references  knots x 3F: frame f's target position (world, m) in columns 3f..3f+2
//   contacts    knots x F: 1 where frame f is in contact at that knot (its weights x contact_gain)
//   lower/upper joint bounds (rad, one per joint after the free flyer); max_change knots x joints:
//               the largest change (rad) from the previous knot's joints (+inf: none)
// Returns knots x nq configurations, each knot warm-started from the previous one.

#include <pinocchio/container/boost-container-limits.hpp>  // (from pinocchio/deprecated)
#include <pinocchio/fwd.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/multibody.hpp>
#include <pinocchio/spatial/explog.hpp>

#include <boost/python.hpp>

#include <Eigen/Cholesky>

#include <stdexcept>

namespace bp = boost::python;

namespace mcplan {

struct Settings {
  int iterations;
  double damping, max_step, posture, contact_gain;
};

class Follower {
 public:
  Follower(const pinocchio::Model& model, const Eigen::MatrixXd& frames, const Eigen::MatrixXd& rotations,
           const Eigen::VectorXd& q_standing, const Settings& settings)
      : model_(model), data_(model), frames_(frames), rotations_(rotations), q_standing_(q_standing), s_(settings),
        J_(6, model.nv), H_(model.nv, model.nv), g_(model.nv), dq_(model.nv) {
    J_.setZero();
  }

  // One configuration near q whose frames best reach the knot's references, joints in [lower, upper].
  Eigen::VectorXd solve(Eigen::VectorXd q, const Eigen::Ref<const Eigen::RowVectorXd>& references,
                        const Eigen::Ref<const Eigen::RowVectorXd>& contacts, const Eigen::VectorXd& lower,
                        const Eigen::VectorXd& upper) {
    const int nv = model_.nv;
    for (int it = 0; it < s_.iterations; ++it) {
      pinocchio::computeJointJacobians(model_, data_, q);   // also the joint placements
      pinocchio::updateFramePlacements(model_, data_);
      // normal equations of the stacked weighted rows: H = A^T A + damping I, g = A^T e
      H_.setIdentity();
      H_ *= s_.damping + s_.posture * s_.posture;
      g_ = s_.posture * s_.posture * pinocchio::difference(model_, q, q_standing_);
      for (Eigen::Index f = 0; f < frames_.rows(); ++f) {
        const auto id = static_cast<pinocchio::FrameIndex>(frames_(f, 0));
        const double w = frames_(f, 1) * (contacts(f) > 0.5 ? s_.contact_gain : 1.0);
        J_.setZero();
        pinocchio::getFrameJacobian(model_, data_, id, pinocchio::LOCAL_WORLD_ALIGNED, J_);
        const pinocchio::SE3& oMf = data_.oMf[id];
        const Eigen::Vector3d position_error = references.segment<3>(3 * f).transpose() - oMf.translation();
        H_.noalias() += w * w * J_.topRows<3>().transpose() * J_.topRows<3>();
        g_.noalias() += w * w * J_.topRows<3>().transpose() * position_error;
        if (frames_(f, 2) > 0.5) {
          const Eigen::Matrix3d& R = oMf.rotation();
          const Eigen::Vector3d rotation_error =
              R * pinocchio::log3(Eigen::Matrix3d(R.transpose() * rotations_.middleCols<3>(3 * f)));
          H_.noalias() += w * w * J_.bottomRows<3>().transpose() * J_.bottomRows<3>();
          g_.noalias() += w * w * J_.bottomRows<3>().transpose() * rotation_error;
        }
      }
      dq_ = H_.llt().solve(g_);
      const double step = dq_.norm();
      if (step > s_.max_step) dq_ *= s_.max_step / step;
      q = pinocchio::integrate(model_, q, dq_);
      q.tail(nv - 6) = q.tail(nv - 6).cwiseMax(lower).cwiseMin(upper);
      if (dq_.norm() < 1e-6) break;
    }
    return q;
  }

 private:
  const pinocchio::Model& model_;
  pinocchio::Data data_;
  Eigen::MatrixXd frames_, rotations_;
  Eigen::VectorXd q_standing_;
  Settings s_;
  pinocchio::Data::Matrix6x J_;
  Eigen::MatrixXd H_;
  Eigen::VectorXd g_, dq_;
};

Eigen::MatrixXd follow(const pinocchio::Model& model, const Eigen::MatrixXd& frames, const Eigen::MatrixXd& rotations,
                       const Eigen::MatrixXd& references, const Eigen::MatrixXd& contacts, const Eigen::VectorXd& q_start,
                       const Eigen::VectorXd& q_standing, const Eigen::VectorXd& lower, const Eigen::VectorXd& upper,
                       const Eigen::MatrixXd& max_change, int iterations, double damping, double max_step,
                       double posture, double contact_gain) {
  const Eigen::Index knots = references.rows(), joints = model.nv - 6, F = frames.rows();
  if (model.nq != model.nv + 1 || q_start.size() != model.nq || q_standing.size() != model.nq || lower.size() != joints ||
      upper.size() != joints || frames.cols() != 3 || rotations.rows() != 3 || rotations.cols() != 3 * F ||
      references.cols() != 3 * F || contacts.rows() != knots || contacts.cols() != F || max_change.rows() != knots ||
      max_change.cols() != joints) {
    throw std::invalid_argument("ik follow: inconsistent sizes (one free flyer, then one variable per joint)");
  }
  Follower follower(model, frames, rotations, q_standing, Settings{iterations, damping, max_step, posture, contact_gain});
  Eigen::MatrixXd out(knots, model.nq);
  Eigen::VectorXd q = q_start;
  for (Eigen::Index k = 0; k < knots; ++k) {
    // never empty: q lies within [lower, upper] already
    const Eigen::VectorXd near_lower = lower.cwiseMax(q.tail(joints) - max_change.row(k).transpose());
    const Eigen::VectorXd near_upper = upper.cwiseMin(q.tail(joints) + max_change.row(k).transpose());
    q = follower.solve(q, references.row(k), contacts.row(k), near_lower, near_upper);
    out.row(k) = q.transpose();
  }
  return out;
}

}  // namespace mcplan

BOOST_PYTHON_MODULE(_ik) {
  bp::import("pinocchio");
  bp::def("follow", &mcplan::follow,
          (bp::arg("model"), bp::arg("frames"), bp::arg("rotations"), bp::arg("references"), bp::arg("contacts"),
           bp::arg("q_start"), bp::arg("q_standing"), bp::arg("lower"), bp::arg("upper"), bp::arg("max_change"),
           bp::arg("iterations"), bp::arg("damping"), bp::arg("max_step"), bp::arg("posture"), bp::arg("contact_gain")),
          "Configurations (knots x nq) following the frames' references (see _ik.cpp and planner_core.ik).");
}
