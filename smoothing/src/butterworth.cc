#include "kinetrace/smoothing/butterworth.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <complex>
#include <cstring>
#include <numbers>
#include <string>
#include <vector>

#include "kinetrace/core/error.h"
#include "kinetrace/smoothing/finite_difference.h"

namespace kt::smoothing {
namespace {

using Complex = std::complex<double>;

std::string Num(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return buf;
}

void CheckOrder(int order) {
  if (order < 1 || order > 20) {
    throw Error::Usage("Butterworth order must be in 1..20 (got " + std::to_string(order) + ")");
  }
}

void CheckSampleRate(double fs) {
  if (!(fs > 0.0) || !std::isfinite(fs)) {
    throw Error::Usage("sample rate must be a positive finite number of Hz (got " + Num(fs) + ")");
  }
}

// Coefficients of Π (x − r_k) in decreasing powers, by successive convolution with [1, −r_k]
// (the order in which numpy.poly multiplies, so rounding matches scipy closely).
std::vector<Complex> PolyFromRoots(const std::vector<Complex>& roots) {
  std::vector<Complex> c{Complex(1.0, 0.0)};
  for (const Complex& r : roots) {
    std::vector<Complex> next(c.size() + 1, Complex(0.0, 0.0));
    for (size_t i = 0; i < c.size(); ++i) {
      next[i] += c[i];
      next[i + 1] -= c[i] * r;
    }
    c = std::move(next);
  }
  return c;
}

// In-place direct form II transposed on x[begin], x[begin+step], ... (count samples); b and a
// already normalised by a[0] and padded to the same length M + 1 = kM + 1. z: state (M values),
// updated. A fixed kM lets the compiler keep the state in registers.
template <int kM>
void FilterInPlaceFixed(const double* b, const double* a, double* z, double* x, Eigen::Index count,
                        Eigen::Index step) {
  double zs[kM];
  double bs[kM + 1];
  double as[kM + 1];
  for (int i = 0; i < kM; ++i) zs[i] = z[i];
  for (int i = 0; i <= kM; ++i) {
    bs[i] = b[i];
    as[i] = a[i];
  }
  for (Eigen::Index n = 0; n < count; ++n) {
    double& slot = x[n * step];
    const double xn = slot;
    const double yn = zs[0] + bs[0] * xn;
    for (int i = 0; i + 1 < kM; ++i) zs[i] = zs[i + 1] + bs[i + 1] * xn - as[i + 1] * yn;
    zs[kM - 1] = bs[kM] * xn - as[kM] * yn;
    slot = yn;
  }
  for (int i = 0; i < kM; ++i) z[i] = zs[i];
}

void FilterInPlaceGeneric(const double* b, const double* a, int m, double* z, double* x,
                          Eigen::Index count, Eigen::Index step) {
  for (Eigen::Index n = 0; n < count; ++n) {
    double& slot = x[n * step];
    const double xn = slot;
    const double yn = z[0] + b[0] * xn;
    for (int i = 0; i + 1 < m; ++i) z[i] = z[i + 1] + b[i + 1] * xn - a[i + 1] * yn;
    z[m - 1] = b[m] * xn - a[m] * yn;
    slot = yn;
  }
}

// Filters count samples starting at x (stride step, which may be negative) in place.
void FilterInPlace(const Eigen::VectorXd& b, const Eigen::VectorXd& a, Eigen::VectorXd& z,
                   double* x, Eigen::Index count, Eigen::Index step) {
  const int m = static_cast<int>(b.size()) - 1;
  if (m == 0) {
    for (Eigen::Index n = 0; n < count; ++n) x[n * step] *= b[0];
    return;
  }
  switch (m) {
    case 1:
      FilterInPlaceFixed<1>(b.data(), a.data(), z.data(), x, count, step);
      break;
    case 2:
      FilterInPlaceFixed<2>(b.data(), a.data(), z.data(), x, count, step);
      break;
    case 3:
      FilterInPlaceFixed<3>(b.data(), a.data(), z.data(), x, count, step);
      break;
    case 4:
      FilterInPlaceFixed<4>(b.data(), a.data(), z.data(), x, count, step);
      break;
    case 6:
      FilterInPlaceFixed<6>(b.data(), a.data(), z.data(), x, count, step);
      break;
    case 8:
      FilterInPlaceFixed<8>(b.data(), a.data(), z.data(), x, count, step);
      break;
    default:
      FilterInPlaceGeneric(b.data(), a.data(), m, z.data(), x, count, step);
      break;
  }
}

// b and a normalised by a[0] and zero-padded to a common length.
void Normalise(const Eigen::VectorXd& b_in, const Eigen::VectorXd& a_in, Eigen::VectorXd* b,
               Eigen::VectorXd* a) {
  if (b_in.size() == 0 || a_in.size() == 0) {
    throw Error::Usage("filter coefficients b and a must not be empty");
  }
  if (a_in[0] == 0.0 || !std::isfinite(a_in[0])) {
    throw Error::Usage("filter coefficient a[0] must be a nonzero finite number");
  }
  const Eigen::Index len = std::max(b_in.size(), a_in.size());
  *b = Eigen::VectorXd::Zero(len);
  *a = Eigen::VectorXd::Zero(len);
  b->head(b_in.size()) = b_in / a_in[0];
  a->head(a_in.size()) = a_in / a_in[0];
}

// buf holds edge free slots, n samples, edge free slots: fill the slots by the padding rule.
void PadEnds(double* buf, Eigen::Index n, Eigen::Index edge, Padding padding) {
  const double* x = buf + edge;
  const double x0 = x[0];
  const double xn = x[n - 1];
  for (Eigen::Index k = 1; k <= edge; ++k) {
    double left = 0.0;
    double right = 0.0;
    switch (padding) {
      case Padding::kOdd:
        left = 2.0 * x0 - x[k];
        right = 2.0 * xn - x[n - 1 - k];
        break;
      case Padding::kEven:
        left = x[k];
        right = x[n - 1 - k];
        break;
      case Padding::kConstant:
        left = x0;
        right = xn;
        break;
      case Padding::kNone:
        break;
    }
    buf[edge - k] = left;
    buf[edge + n - 1 + k] = right;
  }
}

}  // namespace

double DoublePassCorrection(int order) {
  CheckOrder(order);
  return std::pow(std::numbers::sqrt2 - 1.0, 1.0 / (2.0 * order));
}

double DesignCutoffHz(double cutoff_hz, double sample_rate_hz, int order,
                      bool correct_double_pass) {
  CheckOrder(order);
  CheckSampleRate(sample_rate_hz);
  if (!(cutoff_hz > 0.0) || !std::isfinite(cutoff_hz)) {
    throw Error::Usage("Butterworth cutoff must be > 0 Hz (got " + Num(cutoff_hz) + ")");
  }
  const double design = correct_double_pass ? cutoff_hz / DoublePassCorrection(order) : cutoff_hz;
  if (design >= 0.5 * sample_rate_hz) {
    throw Error::Usage("Butterworth cutoff " + Num(cutoff_hz) + " Hz" +
                       (correct_double_pass ? " (design cutoff " + Num(design) +
                                                  " Hz after the double-pass correction)"
                                            : std::string()) +
                       " must be below the Nyquist frequency " + Num(0.5 * sample_rate_hz) + " Hz");
  }
  return design;
}

namespace {

// The digital zpk of scipy's butter: poles (in scipy's order) and gain; the zeros are all −1.
struct DigitalZpk {
  std::vector<Complex> poles;
  double gain = 1.0;
};

DigitalZpk ButterworthZpk(int order, double cutoff_hz, double sample_rate_hz) {
  CheckOrder(order);
  CheckSampleRate(sample_rate_hz);
  if (!(cutoff_hz > 0.0) || !(cutoff_hz < 0.5 * sample_rate_hz)) {
    throw Error::Usage("Butterworth cutoff must be in (0, Nyquist = " + Num(0.5 * sample_rate_hz) +
                       " Hz) (got " + Num(cutoff_hz) + " Hz)");
  }
  const double pi = std::numbers::pi;
  const int n = order;
  // Normalised to Nyquist = 1 and an internal sample rate of 2, as scipy.signal.iirfilter.
  const double wn = 2.0 * cutoff_hz / sample_rate_hz;
  const double fs = 2.0;
  const double warped = 2.0 * fs * std::tan(pi * wn / fs);
  // Analog prototype poles −exp(iπm/(2n)), m = −n+1, −n+3, ..., n−1; scaled to the cutoff.
  std::vector<Complex> poles;
  poles.reserve(n);
  for (int m = -n + 1; m < n; m += 2) {
    Complex p = -std::exp(Complex(0.0, pi * m / (2.0 * n)));
    if (m == 0) p = Complex(-1.0, 0.0);
    poles.push_back(warped * p);
  }
  const double k_analog = std::pow(warped, n);
  // Bilinear transform z = (2fs + s)/(2fs − s); all zeros at z = −1.
  const double fs2 = 2.0 * fs;
  Complex denom(1.0, 0.0);
  std::vector<Complex> zpoles;
  zpoles.reserve(n);
  for (const Complex& p : poles) {
    zpoles.push_back((fs2 + p) / (fs2 - p));
    denom *= (fs2 - p);
  }
  return DigitalZpk{std::move(zpoles), k_analog * (Complex(1.0, 0.0) / denom).real()};
}

}  // namespace

ButterworthCoefficients DesignButterworth(int order, double cutoff_hz, double sample_rate_hz) {
  const DigitalZpk zpk = ButterworthZpk(order, cutoff_hz, sample_rate_hz);
  const int n = order;
  const double k_digital = zpk.gain;
  const std::vector<Complex>& zpoles = zpk.poles;
  const std::vector<Complex> zeros(n, Complex(-1.0, 0.0));
  const std::vector<Complex> bz = PolyFromRoots(zeros);
  const std::vector<Complex> az = PolyFromRoots(zpoles);
  ButterworthCoefficients c;
  c.b.resize(n + 1);
  c.a.resize(n + 1);
  for (int i = 0; i <= n; ++i) {
    c.b[i] = k_digital * bz[i].real();
    c.a[i] = az[i].real();
  }
  return c;
}

Eigen::VectorXd LFilter(const Eigen::VectorXd& b_in, const Eigen::VectorXd& a_in,
                        const Eigen::VectorXd& x, const Eigen::VectorXd& zi, Eigen::VectorXd* zf) {
  Eigen::VectorXd b, a;
  Normalise(b_in, a_in, &b, &a);
  const Eigen::Index m = b.size() - 1;
  Eigen::VectorXd z = Eigen::VectorXd::Zero(m);
  if (zi.size() != 0) {
    if (zi.size() != m) {
      throw Error::Usage("lfilter initial state must have max(len(a), len(b)) - 1 = " +
                         std::to_string(m) + " values (got " + std::to_string(zi.size()) + ")");
    }
    z = zi;
  }
  Eigen::VectorXd y = x;
  if (y.size() > 0) FilterInPlace(b, a, z, y.data(), y.size(), 1);
  if (zf != nullptr) *zf = z;
  return y;
}

Eigen::VectorXd LFilterZi(const Eigen::VectorXd& b_in, const Eigen::VectorXd& a_in) {
  Eigen::VectorXd b, a;
  Normalise(b_in, a_in, &b, &a);
  const Eigen::Index m = b.size() - 1;
  if (m == 0) return Eigen::VectorXd();
  // Steady state z of the DF2T recursion for x ≡ 1: (I − Cᵀ) z = b[1:] − a[1:]·b[0], where C is
  // the companion matrix of a (first row −a[1:], ones on the subdiagonal).
  Eigen::MatrixXd m_mat = Eigen::MatrixXd::Identity(m, m);
  for (Eigen::Index i = 0; i < m; ++i) m_mat(i, 0) += a[i + 1];
  for (Eigen::Index i = 0; i + 1 < m; ++i) m_mat(i, i + 1) -= 1.0;
  Eigen::VectorXd rhs(m);
  for (Eigen::Index i = 0; i < m; ++i) rhs[i] = b[i + 1] - a[i + 1] * b[0];
  return m_mat.partialPivLu().solve(rhs);
}

int PadLengthSamples(PadLength convention, const Eigen::VectorXd& b, const Eigen::VectorXd& a) {
  const int ntaps = static_cast<int>(std::max(b.size(), a.size()));
  return convention == PadLength::kScipy ? 3 * ntaps : 3 * (ntaps - 1);
}

Eigen::VectorXd FiltFilt(const Eigen::VectorXd& b_in, const Eigen::VectorXd& a_in,
                         const Eigen::VectorXd& x, Padding padding, int pad_samples) {
  Eigen::VectorXd b, a;
  Normalise(b_in, a_in, &b, &a);
  const Eigen::Index n = x.size();
  Eigen::Index edge = pad_samples >= 0 ? pad_samples : PadLengthSamples(PadLength::kScipy, b, a);
  if (padding == Padding::kNone) edge = 0;
  if (n <= edge || n == 0) {
    throw Error::Usage(
        "filtfilt needs more samples than the pad length: " + std::to_string(edge + 1) +
        " or more samples needed, got " + std::to_string(n));
  }
  // One buffer, which becomes the result: pad, filter forward and backward in place, then move
  // the middle to the front and shrink (no further allocation, no per-sample allocation).
  const Eigen::Index total = n + 2 * edge;
  Eigen::VectorXd buf(total);
  buf.segment(edge, n) = x;
  PadEnds(buf.data(), n, edge, padding);
  const Eigen::VectorXd zi = LFilterZi(b, a);
  Eigen::VectorXd z = zi * buf[0];
  FilterInPlace(b, a, z, buf.data(), total, 1);
  z = zi * buf[total - 1];
  FilterInPlace(b, a, z, buf.data() + total - 1, total, -1);
  if (edge > 0) {
    std::memmove(buf.data(), buf.data() + edge, static_cast<size_t>(n) * sizeof(double));
    buf.conservativeResize(n);
  }
  return buf;
}

int ExtensionSamples(int n, double fraction) {
  if (!(fraction >= 0.0) || !std::isfinite(fraction)) {
    throw Error::Usage("extension fraction must be >= 0 (got " + Num(fraction) + ")");
  }
  if (n <= 20) return 3;
  return static_cast<int>(std::lround(fraction * n));
}

Eigen::VectorXd ExtendEnds(const Eigen::VectorXd& y, Extension extension, int m,
                           int polynomial_degree, int polynomial_fit_samples) {
  const Eigen::Index n = y.size();
  if (extension == Extension::kNone || m == 0) return y;
  if (m < 0) throw Error::Usage("extension length must be >= 0");
  Eigen::VectorXd out(n + 2 * m);
  out.segment(m, n) = y;
  if (extension == Extension::kPointSymmetric) {
    if (n <= m) {
      throw Error::Usage("point-symmetric extension by " + std::to_string(m) + " samples needs " +
                         std::to_string(m + 1) + " or more samples, got " + std::to_string(n));
    }
    for (int k = 1; k <= m; ++k) {
      out[m - k] = 2.0 * y[0] - y[k];
      out[m + n - 1 + k] = 2.0 * y[n - 1] - y[n - 1 - k];
    }
    return out;
  }
  // Polynomial: least squares on a scaled abscissa (sample index / fit length) for conditioning.
  if (polynomial_degree < 0 || polynomial_degree > 10) {
    throw Error::Usage("polynomial extension degree must be in 0..10");
  }
  const int fit = static_cast<int>(std::min<Eigen::Index>(polynomial_fit_samples, n));
  if (fit <= polynomial_degree) {
    throw Error::Usage("polynomial extension of degree " + std::to_string(polynomial_degree) +
                       " needs more than " + std::to_string(polynomial_degree) +
                       " samples to fit, got " + std::to_string(fit));
  }
  const int d = polynomial_degree;
  const double scale = 1.0 / fit;
  auto powers = [d](double t) {
    Eigen::RowVectorXd row(d + 1);
    double p = 1.0;
    for (int j = 0; j <= d; ++j) {
      row[j] = p;
      p *= t;
    }
    return row;
  };
  Eigen::MatrixXd v(fit, d + 1);
  for (int i = 0; i < fit; ++i) v.row(i) = powers(i * scale);
  const auto qr = v.colPivHouseholderQr();
  // Start: t = i for y[i]; extrapolate to i = −1 … −m.
  const Eigen::VectorXd c_start = qr.solve(y.head(fit));
  // End: t = distance from the last sample, y[n−1−i].
  const Eigen::VectorXd c_end = qr.solve(y.tail(fit).reverse());
  for (int k = 1; k <= m; ++k) {
    const Eigen::RowVectorXd row = powers(-k * scale);
    out[m - k] = row.dot(c_start);
    out[m + n - 1 + k] = row.dot(c_end);
  }
  return out;
}

SosMatrix DesignButterworthSos(int order, double cutoff_hz, double sample_rate_hz) {
  const DigitalZpk zpk = ButterworthZpk(order, cutoff_hz, sample_rate_hz);
  // One pole of each conjugate pair (Im > 0) and the real pole of odd orders.
  std::vector<Complex> upper;
  bool has_real = false;
  double real_pole = 0.0;
  for (const Complex& p : zpk.poles) {
    if (p.imag() > 0.0) upper.push_back(p);
    if (p.imag() == 0.0) {
      has_real = true;
      real_pole = p.real();
    }
  }
  std::sort(upper.begin(), upper.end(),
            [](const Complex& l, const Complex& r) { return std::abs(l) < std::abs(r); });
  const Eigen::Index sections = static_cast<Eigen::Index>(upper.size()) + (has_real ? 1 : 0);
  SosMatrix sos(sections, 6);
  Eigen::Index row = 0;
  if (has_real) sos.row(row++) << 1.0, 1.0, 0.0, 1.0, -real_pole, 0.0;
  for (const Complex& p : upper)
    sos.row(row++) << 1.0, 2.0, 1.0, 1.0, -2.0 * p.real(), std::norm(p);
  sos.row(0).head(3) *= zpk.gain;
  return sos;
}

namespace {

void CheckSos(const SosMatrix& sos) {
  if (sos.rows() == 0) throw Error::Usage("second-order sections must not be empty");
  for (Eigen::Index s = 0; s < sos.rows(); ++s) {
    if (sos(s, 3) == 0.0 || !std::isfinite(sos(s, 3))) {
      throw Error::Usage("second-order section " + std::to_string(s) + ": a0 must be nonzero");
    }
  }
}

Eigen::Vector3d SectionB(const SosMatrix& sos, Eigen::Index s) {
  return sos.row(s).segment<3>(0).transpose() / sos(s, 3);
}
Eigen::Vector3d SectionA(const SosMatrix& sos, Eigen::Index s) {
  return sos.row(s).segment<3>(3).transpose() / sos(s, 3);
}

}  // namespace

Eigen::Matrix<double, Eigen::Dynamic, 2, Eigen::RowMajor> SosFiltZi(const SosMatrix& sos) {
  CheckSos(sos);
  Eigen::Matrix<double, Eigen::Dynamic, 2, Eigen::RowMajor> zi(sos.rows(), 2);
  double scale = 1.0;
  for (Eigen::Index s = 0; s < sos.rows(); ++s) {
    const Eigen::Vector3d b = SectionB(sos, s);
    const Eigen::Vector3d a = SectionA(sos, s);
    zi.row(s) = scale * LFilterZi(b, a).transpose();
    scale *= b.sum() / a.sum();
  }
  return zi;
}

Eigen::VectorXd SosFiltFilt(const SosMatrix& sos, const Eigen::VectorXd& x, Padding padding,
                            int pad_samples) {
  CheckSos(sos);
  const Eigen::Index n = x.size();
  Eigen::Index edge = pad_samples;
  if (edge < 0) {
    const Eigen::Index zb = (sos.col(2).array() == 0.0).count();
    const Eigen::Index za = (sos.col(5).array() == 0.0).count();
    edge = 3 * (2 * sos.rows() + 1 - std::min(zb, za));
  }
  if (padding == Padding::kNone) edge = 0;
  if (n <= edge || n == 0) {
    throw Error::Usage(
        "sosfiltfilt needs more samples than the pad length: " + std::to_string(edge + 1) +
        " or more samples needed, got " + std::to_string(n));
  }
  const Eigen::Index total = n + 2 * edge;
  Eigen::VectorXd buf(total);
  buf.segment(edge, n) = x;
  PadEnds(buf.data(), n, edge, padding);
  const auto zi = SosFiltZi(sos);
  const double first = buf[0];
  for (Eigen::Index s = 0; s < sos.rows(); ++s) {
    const Eigen::VectorXd b = SectionB(sos, s), a = SectionA(sos, s);
    Eigen::VectorXd z = zi.row(s).transpose() * first;
    FilterInPlace(b, a, z, buf.data(), total, 1);
  }
  const double last = buf[total - 1];
  for (Eigen::Index s = 0; s < sos.rows(); ++s) {
    const Eigen::VectorXd b = SectionB(sos, s), a = SectionA(sos, s);
    Eigen::VectorXd z = zi.row(s).transpose() * last;
    FilterInPlace(b, a, z, buf.data() + total - 1, total, -1);
  }
  if (edge > 0) {
    std::memmove(buf.data(), buf.data() + edge, static_cast<size_t>(n) * sizeof(double));
    buf.conservativeResize(n);
  }
  return buf;
}

double DualPassGain(const ButterworthCoefficients& c, double frequency_hz, double sample_rate_hz) {
  const double w = 2.0 * std::numbers::pi * frequency_hz / sample_rate_hz;
  const Complex e = std::exp(Complex(0.0, -w));
  Complex num(0.0, 0.0);
  Complex den(0.0, 0.0);
  Complex p(1.0, 0.0);
  for (Eigen::Index i = 0; i < std::max(c.b.size(), c.a.size()); ++i) {
    if (i < c.b.size()) num += c.b[i] * p;
    if (i < c.a.size()) den += c.a[i] * p;
    p *= e;
  }
  return std::norm(num) / std::norm(den);
}

SmoothedSignal ButterworthFilter(const Eigen::VectorXd& y, double sample_rate_hz,
                                 const ButterworthOptions& options, ButterworthReport* report) {
  if (options.derivatives < 0) throw Error::Usage("number of derivatives must be >= 0");
  const double design =
      DesignCutoffHz(options.cutoff_hz, sample_rate_hz, options.order, options.correct_double_pass);
  ButterworthCoefficients c = DesignButterworth(options.order, design, sample_rate_hz);
  const Eigen::Index n = y.size();
  if (n == 0) throw Error::Usage("Butterworth filter needs at least one sample");
  const int m = options.extension == Extension::kNone
                    ? 0
                    : ExtensionSamples(static_cast<int>(n), options.extension_fraction);
  const int pad = options.padding == Padding::kNone ? 0
                  : options.pad_length_samples >= 0
                      ? options.pad_length_samples
                      : PadLengthSamples(options.pad_length, c.b, c.a);
  if (n + 2 * m <= pad) {
    throw Error::Usage(
        "Butterworth filter: signal too short for the padding: " + std::to_string(n) + " samples" +
        (m > 0 ? " (+2x" + std::to_string(m) + " extension)" : std::string()) + " but " +
        std::to_string(pad) + " padded samples per end need more than " + std::to_string(pad) +
        " samples");
  }
  SmoothedSignal out;
  const double dt = 1.0 / sample_rate_hz;
  auto filtfilt = [&](const Eigen::VectorXd& x) {
    return options.second_order_sections
               ? SosFiltFilt(DesignButterworthSos(options.order, design, sample_rate_hz), x,
                             options.padding, pad)
               : FiltFilt(c.b, c.a, x, options.padding, pad);
  };
  if (m == 0) {
    out.value = filtfilt(y);
    for (int k = 1; k <= options.derivatives; ++k) {
      out.derivatives.push_back(Derivative(out.value, dt, k));
    }
  } else {
    const Eigen::VectorXd filtered = filtfilt(ExtendEnds(
        y, options.extension, m, options.polynomial_degree, options.polynomial_fit_samples));
    out.value = filtered.segment(m, n);
    for (int k = 1; k <= options.derivatives; ++k) {
      out.derivatives.push_back(options.differentiate_before_unpadding
                                    ? Eigen::VectorXd(Derivative(filtered, dt, k).segment(m, n))
                                    : Derivative(out.value, dt, k));
    }
  }
  if (report != nullptr) {
    report->cutoff_hz = options.cutoff_hz;
    report->design_cutoff_hz = design;
    report->extension_samples = m;
    report->pad_samples = pad;
    report->gain = Curve{"dual_pass_gain", "frequency_hz", "gain", {}, {}};
    constexpr int kPoints = 257;
    report->gain.x.reserve(kPoints);
    report->gain.y.reserve(kPoints);
    for (int i = 0; i < kPoints; ++i) {
      const double f = 0.5 * sample_rate_hz * i / (kPoints - 1);
      report->gain.x.push_back(f);
      report->gain.y.push_back(DualPassGain(c, f, sample_rate_hz));
    }
    report->coefficients = std::move(c);
  }
  return out;
}

}  // namespace kt::smoothing
