// The Ceres solver settings shared by the calibration bundle adjustments (internal to calib/).
#pragma once

#include <ceres/ceres.h>

namespace kt::calib::internal {

// Dense Schur, tolerances 1e-12 (function, parameter) and 1e-14 (gradient), silent; at most
// `max_iterations` iterations on `threads` Ceres threads (≥ 1).
inline ceres::Solver::Options BundleSolverOptions(int max_iterations, int threads) {
  ceres::Solver::Options so;
  so.linear_solver_type = ceres::DENSE_SCHUR;
  so.max_num_iterations = max_iterations;
  so.num_threads = threads;
  so.function_tolerance = 1e-12;
  so.gradient_tolerance = 1e-14;
  so.parameter_tolerance = 1e-12;
  so.logging_type = ceres::SILENT;
  return so;
}

}  // namespace kt::calib::internal
