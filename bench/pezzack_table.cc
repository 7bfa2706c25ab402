// The Pezzack benchmark table: acceleration RMSE of every smoothing method, each with its
// automatic parameter, against the accelerometer (Pezzack et al. 1977, ISB version by Vint &
// Hinrichs 1996), on the Raw and the Noisy angle columns.
//
//   build/bench/kt_pezzack_table [path/to/pezzack.txt]
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "kinetrace/core/error.h"
#include "kinetrace/smoothing/finite_difference.h"
#include "kinetrace/smoothing/parametric.h"
#include "kinetrace/smoothing/trajectory_smoothing.h"

namespace {

using namespace kt::smoothing;

struct Pezzack {
  Eigen::VectorXd t, raw, noisy, accel;
};

Pezzack Load(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw kt::Error::Io(path, "cannot open");
  std::string line;
  std::vector<double> t, raw, noisy, accel;
  while (std::getline(in, line)) {
    double a, b, c, d;
    if (std::sscanf(line.c_str(), "%lf %lf %lf %lf", &a, &b, &c, &d) == 4) {
      t.push_back(a);
      raw.push_back(b);
      noisy.push_back(c);
      accel.push_back(d);
    }
  }
  auto v = [](const std::vector<double>& x) {
    return Eigen::Map<const Eigen::VectorXd>(x.data(), static_cast<Eigen::Index>(x.size()));
  };
  return {v(t), v(raw), v(noisy), v(accel)};
}

double Rms(const Eigen::VectorXd& a, const Eigen::VectorXd& b, int skip) {
  const Eigen::Index n = a.size() - 2 * skip;
  return std::sqrt((a.segment(skip, n) - b.segment(skip, n)).squaredNorm() /
                   static_cast<double>(n));
}

struct Row {
  std::string name;
  SeriesSmoothingOptions options;
};

}  // namespace

int main(int argc, char** argv) {
  const std::string path =
      argc > 1 ? argv[1] : std::string(KT_SHARED_DATA_DIR) + "/smoothing/pezzack.txt";
  try {
    const Pezzack p = Load(path);
    // The data are equidistant at Δt = 0.0201 s; the file's times are rounded to 0.1 ms, so
    // rebuild them exactly.
    const double dt = 0.0201;
    const Eigen::VectorXd t = Eigen::VectorXd::LinSpaced(p.t.size(), 0.0, dt * (p.t.size() - 1));
    std::vector<Row> rows;
    for (int m = 2; m <= 5; ++m) {
      Row r{"spline m=" + std::to_string(m) + " GCV", {}};
      r.options.spline.m = m;
      rows.push_back(r);
    }
    for (CutoffSelector s :
         {CutoffSelector::kGcv, CutoffSelector::kAutocorrelation, CutoffSelector::kChallis1999,
          CutoffSelector::kWinter, CutoffSelector::kSnr}) {
      Row r{std::string("butterworth n=2 ") + ToString(s), {}};
      r.options.method = Method::kButterworth;
      r.options.selector = s;
      rows.push_back(r);
    }
    for (CutoffSelector s : {CutoffSelector::kGcv, CutoffSelector::kSnr}) {
      Row r{std::string("ideal low-pass ") + ToString(s), {}};
      r.options.method = Method::kIdealLowPass;
      r.options.selector = s;
      rows.push_back(r);
    }
    {
      Row r{"wiener (estimated spectra)", {}};
      r.options.method = Method::kWiener;
      rows.push_back(r);
    }

    std::printf("Pezzack benchmark (%s): acceleration RMSE vs accelerometer, rad/s^2\n",
                path.c_str());
    std::printf(
        "N = %ld, dt = %.4f s; 'all' = every sample, 'inner' = without 5 samples at "
        "each end\n\n",
        static_cast<long>(t.size()), dt);
    std::printf("%-32s %14s %9s %9s %14s %9s %9s\n", "method", "Raw: param", "all", "inner",
                "Noisy: param", "all", "inner");
    auto param = [](const SeriesReport& r) {
      if (r.main_segment < 0) return std::string("-");
      const SegmentReport& s = r.segments[static_cast<std::size_t>(r.main_segment)];
      char buf[64];
      if (s.spline) {
        std::snprintf(buf, sizeof(buf), "fc=%.2fHz", s.spline->cutoff_hz);
      } else if (r.method == Method::kWiener) {
        std::snprintf(buf, sizeof(buf), "auto");
      } else {
        std::snprintf(buf, sizeof(buf), "fc=%.2fHz", s.cutoff_hz);
      }
      return std::string(buf);
    };
    {
      const Eigen::VectorXd a_raw = SecondDerivative(p.raw, dt);
      const Eigen::VectorXd a_noisy = SecondDerivative(p.noisy, dt);
      std::printf("%-32s %14s %9.2f %9.2f %14s %9.2f %9.2f\n", "no smoothing (2nd differences)",
                  "-", Rms(a_raw, p.accel, 0), Rms(a_raw, p.accel, 5), "-",
                  Rms(a_noisy, p.accel, 0), Rms(a_noisy, p.accel, 5));
    }
    for (Row& row : rows) {
      row.options.derivatives = 2;
      const SeriesSmoothing sr = SmoothSeries(t, p.raw, Eigen::VectorXd(), row.options);
      const SeriesSmoothing sn = SmoothSeries(t, p.noisy, Eigen::VectorXd(), row.options);
      const Eigen::VectorXd ar = sr.derivatives[1].col(0);
      const Eigen::VectorXd an = sn.derivatives[1].col(0);
      std::printf("%-32s %14s %9.2f %9.2f %14s %9.2f %9.2f\n", row.name.c_str(),
                  param(sr.reports[0]).c_str(), Rms(ar, p.accel, 0), Rms(ar, p.accel, 5),
                  param(sn.reports[0]).c_str(), Rms(an, p.accel, 0), Rms(an, p.accel, 5));
    }
    // Parametric: a rich cubic B-spline basis regularised by α (seed eq. 10), α by GCV.
    {
      const int basis = 40;
      const Eigen::MatrixXd A = UniformBSplineDesign(t, t[0], t[t.size() - 1], basis, 3, 0);
      const Eigen::MatrixXd A2 = UniformBSplineDesign(t, t[0], t[t.size() - 1], basis, 3, 2);
      const Eigen::MatrixXd C = DifferenceConstraints(basis, 3);
      auto accel = [&](const Eigen::VectorXd& y, double* alpha) {
        const RegularizedFit f = FitRegularized(A, y, C, {}, {A2});
        *alpha = f.alpha;
        return Eigen::VectorXd(A2 * f.coefficients);
      };
      double alpha_r = 0, alpha_n = 0;
      const Eigen::VectorXd ar = accel(p.raw, &alpha_r);
      const Eigen::VectorXd an = accel(p.noisy, &alpha_n);
      char br[64], bn[64];
      std::snprintf(br, sizeof(br), "a=%.2g", alpha_r);
      std::snprintf(bn, sizeof(bn), "a=%.2g", alpha_n);
      std::printf("%-32s %14s %9.2f %9.2f %14s %9.2f %9.2f\n", "biased B-spline(40) GCV alpha", br,
                  Rms(ar, p.accel, 0), Rms(ar, p.accel, 5), bn, Rms(an, p.accel, 0),
                  Rms(an, p.accel, 5));
    }
    std::printf("\nPublished (Noisy column): quintic GCV spline 4.37, Challis 4.83, Winter 4.98\n");
  } catch (const kt::Error& e) {
    std::fprintf(stderr, "kt_pezzack_table: %s\n", e.what());
    return e.exit_code();
  }
  return 0;
}
