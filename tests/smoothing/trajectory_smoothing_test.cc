#include "kinetrace/smoothing/trajectory_smoothing.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <random>

#include "kinetrace/core/error.h"
#include "kinetrace/smoothing/butterworth.h"

namespace kt::smoothing {
namespace {

constexpr double kRate = 100.0;

// A marker moving on a smooth 3-D path with known derivatives.
Eigen::Vector3d Path(double t, int derivative = 0) {
  const double w1 = 2.0 * M_PI * 1.1, w2 = 2.0 * M_PI * 0.7, w3 = 2.0 * M_PI * 1.6;
  auto s = [&](double a, double w, double ph) {
    // d^k/dt^k of a·sin(w t + ph) = a·w^k·sin(w t + ph + kπ/2)
    return a * std::pow(w, derivative) * std::sin(w * t + ph + derivative * M_PI / 2.0);
  };
  return {s(0.20, w1, 0.3), s(0.10, w2, 1.0), 1.0 + s(0.05, w3, 0.1)};
}

MarkerTrajectories NoisyMarker(std::size_t frames, double sigma, unsigned seed) {
  MarkerTrajectories d(frames, {"M"}, TimeBase::Constant(kRate));
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0.0, sigma);
  for (std::size_t i = 0; i < frames; ++i) {
    const Eigen::Vector3d p = Path(static_cast<double>(i) / kRate);
    d.SetSample(i, 0, p + Eigen::Vector3d(noise(rng), noise(rng), noise(rng)), 0.001, 0b1011);
  }
  return d;
}

double RmsError(const MarkerTrajectories& d, int derivative, std::size_t from, std::size_t to) {
  double sum = 0.0;
  std::size_t n = 0;
  for (std::size_t i = from; i < to; ++i) {
    if (!d.valid(i, 0)) continue;
    sum += (d.position(i, 0) - Path(static_cast<double>(i) / kRate, derivative)).squaredNorm();
    ++n;
  }
  return std::sqrt(sum / static_cast<double>(n));
}

TEST(SmoothTrajectories, BridgesShortGapsKeepsLongGapsMissingAndMarksNonMeasurements) {
  MarkerTrajectories d = NoisyMarker(400, 0.0005, 1);
  for (std::size_t i = 0; i < 5; ++i) d.SetMissing(i, 0);      // leading: stays missing
  for (std::size_t i = 100; i < 104; ++i) d.SetMissing(i, 0);  // 40 ms: bridged
  for (std::size_t i = 200; i < 260; ++i) d.SetMissing(i, 0);  // 0.6 s: stays missing
  SeriesSmoothingOptions o;
  o.max_gap_s = 0.1;
  for (Method method : {Method::kSpline, Method::kButterworth}) {
    o.method = method;
    o.cutoff_hz = 8.0;
    const TrajectorySmoothingResult r = SmoothTrajectories(d, o);
    SCOPED_TRACE(ToString(method));
    for (std::size_t i = 0; i < 5; ++i) EXPECT_FALSE(r.positions.valid(i, 0));
    for (std::size_t i = 100; i < 104; ++i) {
      ASSERT_TRUE(r.positions.valid(i, 0));
      EXPECT_EQ(r.positions.camera_mask(i, 0), 0u);  // bridged: no camera saw it
      EXPECT_LT((r.positions.position(i, 0) - Path(i / kRate)).norm(), 0.003);
    }
    for (std::size_t i = 200; i < 260; ++i) EXPECT_FALSE(r.positions.valid(i, 0));
    EXPECT_TRUE(r.positions.valid(150, 0));
    EXPECT_EQ(r.positions.camera_mask(150, 0), 0b1011u);    // measured: mask carried
    EXPECT_TRUE(std::isnan(r.positions.residual(150, 0)));  // but not a measurement
    ASSERT_EQ(r.reports[0].size(), 1u);                     // joint by default
    const SeriesReport& rep = r.reports[0][0];
    ASSERT_EQ(rep.segments.size(), 2u);
    EXPECT_EQ(rep.segments[0].first, 5u);
    EXPECT_EQ(rep.segments[0].last, 199u);
    EXPECT_EQ(rep.segments[0].filled_samples, 4u);
    EXPECT_EQ(rep.segments[1].first, 260u);
    EXPECT_EQ(rep.main_segment, 0);
    EXPECT_EQ(rep.samples_left_missing, 65u);
  }
}

// A gap of min_bridge_run samples or more is bridged at a segment's end only with that many valid
// samples beyond it; inside a segment a lone sample between two gaps stays (both gaps have
// support on their far sides).
TEST(SmoothTrajectories, NoBridgeTowardsALoneSampleAtASegmentEnd) {
  MarkerTrajectories d = NoisyMarker(300, 0.0005, 4);
  for (std::size_t i = 1; i < 5; ++i) d.SetMissing(i, 0);  // frame 0 alone before a gap
  for (std::size_t i = 100; i < 103; ++i) d.SetMissing(i, 0);
  for (std::size_t i = 104; i < 107; ++i) d.SetMissing(i, 0);  // frame 103 alone inside
  for (std::size_t i = 280; i < 285; ++i) d.SetMissing(i, 0);
  for (std::size_t i = 287; i < 300; ++i) d.SetMissing(i, 0);  // frames 285–286 at the end
  SeriesSmoothingOptions o;
  o.max_gap_s = 0.1;
  for (Method method : {Method::kSpline, Method::kButterworth}) {
    o.method = method;
    o.cutoff_hz = 8.0;
    o.min_bridge_run = 3;
    SCOPED_TRACE(ToString(method));
    const TrajectorySmoothingResult r = SmoothTrajectories(d, o);
    const SeriesReport& rep = r.reports[0][0];
    ASSERT_EQ(rep.segments.size(), 3u);
    EXPECT_EQ(rep.segments[0].first, 0u);
    EXPECT_EQ(rep.segments[0].last, 0u);
    EXPECT_FALSE(rep.segments[0].smoothed);
    EXPECT_EQ(rep.segments[1].first, 5u);
    EXPECT_EQ(rep.segments[1].last, 279u);
    EXPECT_EQ(rep.segments[1].filled_samples, 6u);  // 100–102 and 104–106
    EXPECT_EQ(rep.segments[2].first, 285u);
    EXPECT_EQ(rep.segments[2].last, 286u);
    for (std::size_t i = 0; i < 5; ++i) EXPECT_FALSE(r.positions.valid(i, 0)) << i;
    for (std::size_t i = 100; i < 107; ++i) {
      ASSERT_TRUE(r.positions.valid(i, 0)) << i;
      EXPECT_LT((r.positions.position(i, 0) - Path(i / kRate)).norm(), 0.003);
    }
    for (std::size_t i = 280; i < 300; ++i) EXPECT_FALSE(r.positions.valid(i, 0)) << i;
    // min_bridge_run 1: every gap up to max_gap_s bridged, as before the rule.
    o.min_bridge_run = 1;
    const TrajectorySmoothingResult all = SmoothTrajectories(d, o);
    ASSERT_EQ(all.reports[0][0].segments.size(), 1u);
    EXPECT_EQ(all.reports[0][0].segments[0].last, 286u);
    for (std::size_t i = 0; i < 287; ++i) EXPECT_TRUE(all.positions.valid(i, 0)) << i;
  }
  // Frames lost now and then (every other frame at the start, every third at the end): short
  // gaps, bridged however short the runs between them; one segment, every frame smoothed.
  MarkerTrajectories sparse = NoisyMarker(300, 0.0005, 5);
  for (std::size_t i = 1; i < 40; i += 2) sparse.SetMissing(i, 0);
  for (std::size_t i = 262; i < 300; i += 3) sparse.SetMissing(i, 0);
  o.method = Method::kSpline;
  o.min_bridge_run = 3;
  const TrajectorySmoothingResult r = SmoothTrajectories(sparse, o);
  ASSERT_EQ(r.reports[0][0].segments.size(), 1u);
  EXPECT_EQ(r.reports[0][0].segments[0].first, 0u);
  EXPECT_EQ(r.reports[0][0].segments[0].last, 299u);
  for (std::size_t i = 0; i < 300; ++i) EXPECT_TRUE(r.positions.valid(i, 0)) << i;
  o.min_bridge_run = 0;
  EXPECT_THROW(SmoothTrajectories(d, o), kt::Error);
}

TEST(SmoothTrajectories, JointSplineIsRotationInvariant) {
  const MarkerTrajectories d = NoisyMarker(300, 0.001, 2);
  const Eigen::Matrix3d R =
      Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, -0.5).normalized()).toRotationMatrix();
  MarkerTrajectories rotated = d;
  for (std::size_t i = 0; i < d.num_frames(); ++i) rotated.SetPosition(i, 0, R * d.position(i, 0));
  SeriesSmoothingOptions o;  // quintic GCV spline, joint
  const TrajectorySmoothingResult a = SmoothTrajectories(d, o);
  const TrajectorySmoothingResult b = SmoothTrajectories(rotated, o);
  EXPECT_NEAR(a.reports[0][0].segments[0].spline->p, b.reports[0][0].segments[0].spline->p,
              1e-6 * a.reports[0][0].segments[0].spline->p);
  for (std::size_t i = 0; i < d.num_frames(); ++i) {
    EXPECT_LT((R * a.positions.position(i, 0) - b.positions.position(i, 0)).norm(), 1e-9);
    EXPECT_LT((R * a.derivatives[1].position(i, 0) - b.derivatives[1].position(i, 0)).norm(), 1e-6);
  }
  // Per coordinate: three parameters, and in general not rotation invariant.
  o.joint = false;
  const TrajectorySmoothingResult c = SmoothTrajectories(d, o);
  EXPECT_EQ(c.reports[0].size(), 3u);
}

TEST(SmoothTrajectories, SmoothedDerivativesBeatRawDifferences) {
  const MarkerTrajectories d = NoisyMarker(600, 0.001, 3);
  SeriesSmoothingOptions o;
  const TrajectorySmoothingResult r = SmoothTrajectories(d, o);
  // Raw: second differences of the noisy data, σ_acc ≈ √6·σ·fs² ≈ 24 m/s².
  double raw = 0.0;
  for (std::size_t i = 1; i + 1 < 600; ++i) {
    const Eigen::Vector3d a =
        (d.position(i + 1, 0) - 2.0 * d.position(i, 0) + d.position(i - 1, 0)) * kRate * kRate;
    raw += (a - Path(i / kRate, 2)).squaredNorm();
  }
  raw = std::sqrt(raw / 598.0);
  const double pos = RmsError(r.positions, 0, 30, 570);
  const double acc = RmsError(r.derivatives[1], 2, 30, 570);
  EXPECT_LT(pos, 0.001);       // below the noise
  EXPECT_LT(acc, raw / 20.0);  // differentiation after smoothing
  EXPECT_LT(acc, 1.5);         // ≈ 12 % of the path's peak acceleration (12.6 m/s²)
}

TEST(SmoothTrajectories, FilterOnGapFreeDataEqualsTheFilterItself) {
  const MarkerTrajectories d = NoisyMarker(200, 0.001, 4);
  SeriesSmoothingOptions o;
  o.method = Method::kButterworth;
  o.cutoff_hz = 6.0;
  o.derivatives = 1;
  const TrajectorySmoothingResult r = SmoothTrajectories(d, o);
  Eigen::VectorXd x(200);
  for (int i = 0; i < 200; ++i) x[i] = d.position(static_cast<std::size_t>(i), 0).x();
  ButterworthOptions b;
  b.cutoff_hz = 6.0;
  b.derivatives = 1;
  const SmoothedSignal s = ButterworthFilter(x, kRate, b);
  for (int i = 0; i < 200; ++i) {
    EXPECT_NEAR(r.positions.position(static_cast<std::size_t>(i), 0).x(), s.value[i], 1e-12);
    EXPECT_NEAR(r.derivatives[0].position(static_cast<std::size_t>(i), 0).x(), s.derivatives[0][i],
                1e-9);
  }
}

TEST(SmoothSeries, ShortSegmentsAreReportedAndLeftMissing) {
  Eigen::VectorXd t = Eigen::VectorXd::LinSpaced(40, 0.0, 0.39);
  Eigen::MatrixXd y = t.array().sin().matrix();
  for (int i = 3; i < 30; ++i) y(i, 0) = NAN;  // segment [0,2] (3 samples), then [30,39]
  SeriesSmoothingOptions o;                    // quintic: needs ≥ 6 samples
  const SeriesSmoothing s = SmoothSeries(t, y, Eigen::VectorXd(), o);
  ASSERT_EQ(s.reports[0].segments.size(), 2u);
  EXPECT_FALSE(s.reports[0].segments[0].smoothed);
  EXPECT_NE(s.reports[0].segments[0].note.find("too short"), std::string::npos);
  EXPECT_TRUE(s.reports[0].segments[1].smoothed);
  EXPECT_FALSE(s.valid[1]);
  EXPECT_TRUE(s.valid[35]);
}

TEST(SmoothSeries, RejectsImpossibleRequests) {
  Eigen::VectorXd t = Eigen::VectorXd::LinSpaced(50, 0.0, 0.49);
  const Eigen::MatrixXd y = t;
  SeriesSmoothingOptions o;
  o.method = Method::kButterworth;
  o.cutoff_hz = 5.0;
  Eigen::VectorXd uneven = t;
  uneven[20] += 0.003;
  EXPECT_THROW(SmoothSeries(uneven, y, Eigen::VectorXd(), o), Error);  // filters need a rate
  o.method = Method::kSpline;
  o.spline.m = 1;
  o.derivatives = 2;  // a linear spline has one derivative
  EXPECT_THROW(SmoothSeries(t, y, Eigen::VectorXd(), o), Error);
  Eigen::VectorXd backwards = t;
  backwards[5] = backwards[4];
  o.derivatives = 1;
  EXPECT_THROW(SmoothSeries(backwards, y, Eigen::VectorXd(), o), Error);
}

}  // namespace
}  // namespace kt::smoothing

namespace kt::smoothing {
namespace {

TEST(SmoothTrajectories, SameResultForAnyThreadCount) {
  MarkerTrajectories d(300, {"A", "B", "C", "D", "E"}, TimeBase::Constant(kRate));
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0.0, 0.001);
  for (std::size_t m = 0; m < 5; ++m) {
    for (std::size_t i = 0; i < 300; ++i) {
      if (m == 2 && i > 100 && i < 140) continue;  // a long gap in one marker
      d.SetSample(i, m, Path(i / kRate + 0.3 * m) + Eigen::Vector3d(noise(rng), noise(rng), 0));
    }
  }
  SeriesSmoothingOptions o;
  o.threads = 1;
  const TrajectorySmoothingResult one = SmoothTrajectories(d, o);
  o.threads = 3;
  const TrajectorySmoothingResult three = SmoothTrajectories(d, o);
  for (std::size_t m = 0; m < 5; ++m) {
    for (std::size_t i = 0; i < 300; ++i) {
      ASSERT_EQ(one.positions.valid(i, m), three.positions.valid(i, m));
      if (!one.positions.valid(i, m)) continue;
      EXPECT_EQ(one.positions.position(i, m), three.positions.position(i, m));  // bit-exact
      EXPECT_EQ(one.derivatives[1].position(i, m), three.derivatives[1].position(i, m));
    }
  }
  EXPECT_FALSE(one.positions.valid(120, 2));
}

}  // namespace
}  // namespace kt::smoothing

namespace kt::smoothing {
namespace {

TEST(SmoothingEnums, FromStringInvertsToStringAndNamesTheKnownOnes) {
  for (Method m : {Method::kSpline, Method::kButterworth, Method::kIdealLowPass, Method::kWiener,
                   Method::kPolynomial}) {
    EXPECT_EQ(MethodFromString(ToString(m)), m);
  }
  for (CutoffSelector c :
       {CutoffSelector::kGcv, CutoffSelector::kAutocorrelation, CutoffSelector::kChallis1999,
        CutoffSelector::kWinter, CutoffSelector::kSnr}) {
    EXPECT_EQ(SelectorFromString(ToString(c)), c);
  }
  EXPECT_EQ(MethodNames().size(), 5u);
  EXPECT_EQ(SelectorNames().size(), 5u);
  EXPECT_EQ(MethodFromString("fft"), Method::kIdealLowPass);
  EXPECT_EQ(SelectorFromString("challis"), CutoffSelector::kAutocorrelation);
  EXPECT_EQ(SplineModeFromString("variance"), SplineMode::kGivenVariance);
  EXPECT_EQ(SplineModeFromString("p"), SplineMode::kGivenP);
  try {
    MethodFromString("Spline");
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), Error::Kind::kUsage);
    EXPECT_NE(std::string(e.what()).find("butterworth"), std::string::npos) << e.what();
  }
  EXPECT_THROW(SelectorFromString(""), Error);
  EXPECT_THROW(SplineModeFromString("given_p"), Error);
}

}  // namespace
}  // namespace kt::smoothing
