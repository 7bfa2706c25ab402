// Per-camera gross-error rates with pair outliers shared between their cameras (see
// diagnose_context.h).
//
// A held-out outlier is the camera's own; a pair outlier is one of its two cameras', shared in
// proportion to their outlier rates. The rates are estimated for independent per-camera gross
// errors (P(pair outlier) ≈ p_a + p_b) by expectation–maximisation from an even split, with a
// weak prior (kPriorTests pseudo-tests at the pooled rate) so that a split the data cannot
// decide — pairs of only two cameras, whose likelihood depends on p_a + p_b alone — stays near
// even instead of drifting to one camera. Where the pairs of several cameras or held-out
// residuals tell them apart, a camera that errs alone gets its pairs' outliers and its partners
// keep their own low rates.
#include <Eigen/Core>
#include <algorithm>
#include <cmath>

#include "diagnose_context.h"

namespace kt::reconstruct::internal {
namespace {

constexpr double kPriorTests = 200.0;

// The expected gross errors per camera (count) after EM on the rates.
std::vector<double> ShareCounts(const Eigen::MatrixXd& pair_count, const std::vector<long>& own,
                                const std::vector<long>& tests, double pooled) {
  const int nc = static_cast<int>(own.size());
  std::vector<double> count(nc, 0.0), rate(nc, 0.0);
  auto update_rates = [&]() {
    double change = 0.0;
    for (int c = 0; c < nc; ++c) {
      const double r = (count[c] + kPriorTests * pooled) / (tests[c] + kPriorTests);
      change = std::max(change, std::abs(r - rate[c]));
      rate[c] = r;
    }
    return change;
  };
  for (int c = 0; c < nc; ++c) {
    count[c] = static_cast<double>(own[c]) + 0.5 * pair_count.row(c).sum();
  }
  update_rates();
  for (int it = 0; it < 10000; ++it) {
    for (int c = 0; c < nc; ++c) {
      count[c] = static_cast<double>(own[c]);
      for (int b = 0; b < nc; ++b) {
        if (pair_count(c, b) == 0.0) continue;
        const double sum = rate[c] + rate[b];
        count[c] += pair_count(c, b) * (sum > 0.0 ? rate[c] / sum : 0.5);
      }
    }
    if (update_rates() <= 1e-12 * std::max(pooled, 1e-9)) break;
  }
  return count;
}

}  // namespace

void ShareOutlierRates(const DiagnoseContext& ctx, std::vector<CameraDiagnosis>* cameras) {
  const int nc = ctx.nc;
  const std::vector<long>& tests = ctx.outlier_tests;
  Eigen::MatrixXd pair_count = Eigen::MatrixXd::Zero(nc, nc);
  for (const auto& [a, b] : ctx.pair_outlier_cameras) {
    pair_count(a, b) += 1.0;
    pair_count(b, a) += 1.0;
  }
  double pooled_count = static_cast<double>(ctx.pair_outlier_cameras.size()), pooled_tests = 0.0;
  std::vector<long> own(nc);
  for (int c = 0; c < nc; ++c) {
    own[c] = (*cameras)[c].outliers;
    pooled_count += static_cast<double>(own[c]);
    pooled_tests += static_cast<double>(tests[c]);
  }
  const double pooled = pooled_tests > 0.0 ? pooled_count / pooled_tests : 0.0;
  const std::vector<double> count = ShareCounts(pair_count, own, tests, pooled);
  for (int c = 0; c < nc; ++c) {
    CameraDiagnosis& cd = (*cameras)[c];
    long pair_outliers = 0;
    for (int b = 0; b < nc; ++b) pair_outliers += std::lround(pair_count(c, b));
    cd.pair_outliers = pair_outliers;
    cd.outlier_fraction = tests[c] > 0 ? count[c] / tests[c] : 0.0;
    if (!cd.systematic && ctx.th.OutliersSignificant(count[c], tests[c])) {
      cd.systematic = true;
      cd.kind = ErrorKind::kOutliers;
      cd.magnitude = cd.outlier_fraction;
      cd.reasons.insert(cd.reasons.begin(),
                        Fmt("outliers: %.1f %% of the observations beyond %.0f σ",
                            100.0 * cd.outlier_fraction, ctx.opt.outlier_sigma));
    }
  }
}

}  // namespace kt::reconstruct::internal
