// The Pezzack et al. 1977 benchmark (Vint & Hinrichs 1996 version) for the frequency-domain
// smoothing tests: 142 samples, Δt = 0.0201 s, columns Time Raw Noisy Accel.
#pragma once

#include <gtest/gtest.h>

#include <Eigen/Core>
#include <cmath>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "kinetrace/smoothing/finite_difference.h"
#include "test_support.h"

namespace kt::testing {

struct PezzackData {
  double dt = 0.0201;
  Eigen::VectorXd time, raw, noisy, accel;
};

// Reads the table after the dashed separator line; fails the test if the file is missing or has
// not 142 rows.
inline PezzackData LoadPezzack() {
  PezzackData data;
  std::ifstream in(SharedData("smoothing/pezzack.txt"));
  EXPECT_TRUE(in.good()) << "pezzack.txt missing";
  std::string line;
  bool table = false;
  std::vector<double> columns[4];
  while (std::getline(in, line)) {
    if (!table) {
      table = line.rfind("----", 0) == 0;
      continue;
    }
    std::istringstream row(line);
    double v[4];
    if (row >> v[0] >> v[1] >> v[2] >> v[3]) {
      for (int c = 0; c < 4; ++c) columns[c].push_back(v[c]);
    }
  }
  EXPECT_EQ(columns[0].size(), 142u);
  auto to_vector = [](const std::vector<double>& c) {
    return Eigen::VectorXd(Eigen::Map<const Eigen::VectorXd>(c.data(), c.size()));
  };
  data.time = to_vector(columns[0]);
  data.raw = to_vector(columns[1]);
  data.noisy = to_vector(columns[2]);
  data.accel = to_vector(columns[3]);
  return data;
}

inline double Rmse(const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
  return std::sqrt((a - b).squaredNorm() / static_cast<double>(a.size()));
}

// Raw double differentiation of the noisy column (central second differences).
inline Eigen::VectorXd RawSecondDifference(const PezzackData& data) {
  return kt::smoothing::SecondDerivative(data.noisy, data.dt);
}

}  // namespace kt::testing
