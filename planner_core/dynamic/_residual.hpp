// Shared by the compiled residuals (_distance.cpp, _frames.cpp): the headers and Crocoddyl types they
// use, and the Pinocchio data they read from a residual's shared data.
#pragma once

// Pinocchio first: its joint variant needs a larger Boost.MPL list size than Boost.Python's default.
#include <pinocchio/container/boost-container-limits.hpp>  // (from pinocchio/deprecated)
#include <pinocchio/fwd.hpp>
#include <pinocchio/multibody.hpp>

#include <boost/python.hpp>

#include <crocoddyl/core/residual-base.hpp>
#include <crocoddyl/multibody/data/multibody.hpp>
#include <crocoddyl/multibody/states/multibody.hpp>

#include <stdexcept>
#include <string>

namespace mcplan {

typedef crocoddyl::ResidualModelAbstractTpl<double> ResidualModelAbstract;
typedef crocoddyl::ResidualDataAbstractTpl<double> ResidualDataAbstract;
typedef crocoddyl::DataCollectorAbstractTpl<double> DataCollectorAbstract;
typedef crocoddyl::StateMultibodyTpl<double> StateMultibody;
typedef Eigen::Matrix<double, 6, Eigen::Dynamic> Matrix6x;

/// The Pinocchio data behind a residual's shared data, which must be a DataCollectorMultibody
/// (`residual` names the residual in the error).
inline pinocchio::DataTpl<double>* multibody_data(DataCollectorAbstract* shared, const std::string& residual) {
  auto* multibody = dynamic_cast<crocoddyl::DataCollectorMultibodyTpl<double>*>(shared);
  if (multibody == nullptr) throw std::invalid_argument(residual + ": the shared data must be a DataCollectorMultibody");
  return multibody->pinocchio;
}

}  // namespace mcplan
