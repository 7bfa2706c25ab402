#include "spectral_internal.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <string>
#include <unsupported/Eigen/FFT>

#include "kinetrace/core/error.h"

namespace kt::smoothing::internal {
namespace {

// kissfft handles a prime factor p by a generic O(p) per element butterfly; above this, Bluestein's
// three power-of-two transforms of length ≥ 2M are cheaper.
constexpr int kMaxDirectPrime = 61;

int LargestPrimeFactor(int m) {
  int largest = 1;
  for (int p = 2; static_cast<std::int64_t>(p) * p <= m; ++p) {
    while (m % p == 0) {
      largest = p;
      m /= p;
    }
  }
  return m > 1 ? std::max(largest, m) : largest;
}

// One FFT object per thread, so that kissfft's plans (twiddle tables) are reused across calls;
// forgotten when more than 8 distinct lengths have been used, to bound the memory.
Eigen::FFT<double>& CachedFft(int length) {
  thread_local Eigen::FFT<double> fft;
  thread_local std::vector<int> lengths;
  if (std::find(lengths.begin(), lengths.end(), length) == lengths.end()) {
    if (lengths.size() >= 8) {
      fft.impl().clear();
      lengths.clear();
    }
    lengths.push_back(length);
  }
  fft.SetFlag(Eigen::FFT<double>::Unscaled);
  return fft;
}

// Forward transform, either sign, unscaled. sign = −1: e^{−2πi kn/M}; +1: e^{+2πi kn/M}.
std::vector<Complex> Dft(const std::vector<Complex>& x, int sign) {
  const int m = static_cast<int>(x.size());
  std::vector<Complex> out;
  if (m == 0) return out;
  if (LargestPrimeFactor(m) <= kMaxDirectPrime) {
    Eigen::FFT<double>& fft = CachedFft(m);
    if (sign < 0) {
      fft.fwd(out, x);
    } else {
      fft.inv(out, x);
    }
    return out;
  }
  // Bluestein: kn = (k² + n² − (k − n)²)/2, so X_k = w_k Σ_n (x_n w_n) conj(w_{k−n}) with the
  // chirp w_n = e^{sign·iπ n²/M}. n² is reduced modulo 2M to keep the phase accurate. The chirp
  // and the transform of its conjugate depend only on (M, sign) and are kept per thread for the
  // last length, with the work buffers (large fresh allocations cost page faults every call).
  struct BluesteinPlan {
    int m = 0;
    int sign = 0;
    int length = 0;
    std::vector<Complex> chirp;
    std::vector<Complex> chirp_transform;
    std::vector<Complex> work;
    std::vector<Complex> work_transform;
  };
  thread_local BluesteinPlan plans[2];
  BluesteinPlan& plan = plans[sign < 0 ? 0 : 1];
  if (plan.m != m) {
    plan.m = m;
    plan.sign = sign;
    plan.chirp.resize(m);
    const std::int64_t two_m = 2 * static_cast<std::int64_t>(m);
    for (int i = 0; i < m; ++i) {
      const std::int64_t sq = (static_cast<std::int64_t>(i) * i) % two_m;
      const double phase = sign * std::numbers::pi * static_cast<double>(sq) / m;
      plan.chirp[i] = Complex(std::cos(phase), std::sin(phase));
    }
    plan.length = 1;
    while (plan.length < 2 * m - 1) plan.length *= 2;
    plan.work.assign(plan.length, Complex(0.0, 0.0));
    plan.work[0] = std::conj(plan.chirp[0]);
    for (int i = 1; i < m; ++i) {
      plan.work[i] = plan.work[plan.length - i] = std::conj(plan.chirp[i]);
    }
    CachedFft(plan.length).fwd(plan.chirp_transform, plan.work);
  }
  const int length = plan.length;
  Eigen::FFT<double>& fft = CachedFft(length);
  std::vector<Complex>& a = plan.work;
  for (int i = 0; i < m; ++i) a[i] = x[i] * plan.chirp[i];
  std::fill(a.begin() + m, a.end(), Complex(0.0, 0.0));
  fft.fwd(plan.work_transform, a);
  for (int i = 0; i < length; ++i) plan.work_transform[i] *= plan.chirp_transform[i];
  fft.inv(a, plan.work_transform);  // unscaled
  out.resize(m);
  const double scale = 1.0 / length;
  for (int k = 0; k < m; ++k) out[k] = a[k] * scale * plan.chirp[k];
  return out;
}

// The extension of samples d (already detrended) for the given end handling.
std::vector<Complex> Extend(const Eigen::VectorXd& d, EndHandling ends) {
  const int n = static_cast<int>(d.size());
  std::vector<Complex> ext;
  if (ends == EndHandling::kPeriodic) {
    ext.resize(n);
    for (int i = 0; i < n; ++i) ext[i] = d[i];
    return ext;
  }
  const double sign = ends == EndHandling::kMirror ? 1.0 : -1.0;
  ext.resize(2 * n - 2);
  for (int i = 0; i < n; ++i) ext[i] = d[i];
  for (int i = 1; i <= n - 2; ++i) ext[2 * n - 2 - i] = sign * d[i];
  return ext;
}

// The line (offset, slope per sample) of the detrend applied to y.
void FitLine(const Eigen::VectorXd& y, Detrend detrend, double* offset, double* slope) {
  const int n = static_cast<int>(y.size());
  *offset = 0.0;
  *slope = 0.0;
  if (detrend == Detrend::kEndPoints) {
    *offset = y[0];
    *slope = (y[n - 1] - y[0]) / (n - 1);
  } else if (detrend == Detrend::kLeastSquares) {
    const double mean_i = 0.5 * (n - 1);
    const double mean_y = y.mean();
    double sxy = 0.0;
    double sxx = 0.0;
    for (int i = 0; i < n; ++i) {
      sxy += (i - mean_i) * (y[i] - mean_y);
      sxx += (i - mean_i) * (i - mean_i);
    }
    *slope = sxy / sxx;
    *offset = mean_y - *slope * mean_i;
  }
}

}  // namespace

std::vector<Complex> ForwardDft(const std::vector<Complex>& x) { return Dft(x, -1); }

std::vector<Complex> InverseDft(const std::vector<Complex>& spectrum) {
  std::vector<Complex> out = Dft(spectrum, +1);
  const double scale = out.empty() ? 1.0 : 1.0 / static_cast<double>(out.size());
  for (Complex& c : out) c *= scale;
  return out;
}

void ValidateSignal(const Eigen::VectorXd& y, double sample_rate_hz, const char* who) {
  if (y.size() < 4) {
    throw Error::Usage(std::string(who) + ": needs at least 4 samples, got " +
                       std::to_string(y.size()));
  }
  if (y.size() > (1 << 28)) throw Error::Usage(std::string(who) + ": too many samples");
  if (!std::isfinite(sample_rate_hz) || sample_rate_hz <= 0.0) {
    throw Error::Usage(std::string(who) + ": the sample rate must be finite and > 0 Hz");
  }
  for (Eigen::Index i = 0; i < y.size(); ++i) {
    if (!std::isfinite(y[i])) {
      throw Error::Usage(std::string(who) + ": sample " + std::to_string(i) + " is not finite");
    }
  }
}

Prepared Prepare(const Eigen::VectorXd& y, double sample_rate_hz, EndHandling ends,
                 Detrend detrend) {
  Prepared p;
  p.n = static_cast<int>(y.size());
  p.fs = sample_rate_hz;
  p.ends = ends;
  p.detrend = ends == EndHandling::kPointSymmetric ? Detrend::kEndPoints : detrend;
  FitLine(y, p.detrend, &p.line_offset, &p.line_slope);
  Eigen::VectorXd d(p.n);
  for (int i = 0; i < p.n; ++i) d[i] = y[i] - (p.line_offset + p.line_slope * i);
  if (ends == EndHandling::kPointSymmetric) {
    d[0] = 0.0;  // exactly, not up to rounding
    d[p.n - 1] = 0.0;
  }
  const std::vector<Complex> ext = Extend(d, ends);
  p.m = static_cast<int>(ext.size());
  p.spectrum = ForwardDft(ext);
  return p;
}

std::vector<double> OneSidedPower(const Prepared& p) {
  std::vector<double> power(p.m / 2 + 1);
  for (int j = 0; j <= p.m / 2; ++j) power[j] = std::norm(p.spectrum[j]) / p.m;
  return power;
}

SmoothedSignal ApplyGain(const Prepared& p, const std::vector<double>& gain, int derivatives) {
  SmoothedSignal out;
  const int m = p.m;
  const bool has_nyquist = m % 2 == 0;
  std::vector<Complex> filtered(m);
  for (int k = 0; k < m; ++k) filtered[k] = p.spectrum[k] * gain[OneSided(k, m)];
  std::vector<Complex> buffer(m);
  for (int order = 0; order <= derivatives; ++order) {
    for (int k = 0; k < m; ++k) {
      if (order == 0) {
        buffer[k] = filtered[k];
        continue;
      }
      const int signed_k = k <= m / 2 ? k : k - m;
      const double omega = 2.0 * std::numbers::pi * p.fs * signed_k / m;
      if (has_nyquist && k == m / 2 && order % 2 == 1) {
        buffer[k] = 0.0;
        continue;
      }
      // (iω)^order
      Complex factor(1.0, 0.0);
      for (int r = 0; r < order; ++r) factor *= Complex(0.0, omega);
      buffer[k] = filtered[k] * factor;
    }
    const std::vector<Complex> time = InverseDft(buffer);
    Eigen::VectorXd v(p.n);
    for (int i = 0; i < p.n; ++i) v[i] = time[i].real();
    if (order == 0) {
      for (int i = 0; i < p.n; ++i) v[i] += p.line_offset + p.line_slope * i;
      out.value = std::move(v);
    } else {
      if (order == 1) v.array() += p.line_slope * p.fs;
      out.derivatives.push_back(std::move(v));
    }
  }
  return out;
}

TraceTerms SmootherTraceTerms(const Prepared& p) {
  TraceTerms terms;
  const int half = p.m / 2;
  terms.per_bin.assign(half + 1, 0.0);
  for (int j = 0; j <= half; ++j) {
    switch (p.ends) {
      case EndHandling::kPeriodic:
        terms.per_bin[j] = (j == 0 || 2 * j == p.m) ? 1.0 : 2.0;
        break;
      case EndHandling::kMirror:
        terms.per_bin[j] = 1.0;
        break;
      case EndHandling::kPointSymmetric:
        terms.per_bin[j] = (j == 0 || j == half) ? 0.0 : 1.0;
        break;
    }
  }
  if (p.ends == EndHandling::kPointSymmetric) {
    terms.base = 2.0;
    return terms;
  }
  if (p.detrend == Detrend::kNone) return terms;
  // A = L + A0(I − L) with L = U Vᵀ the line projection (rank 2): tr(A) = 2 + tr(A0) − tr(VᵀA0U),
  // and vᵀA0u = (1/M) Σ_k H_k Û_k conj(V̂_k) with Û the transform of the extended u and V̂ that of
  // v zero-padded to M.
  terms.base = 2.0;
  const int n = p.n;
  Eigen::VectorXd u0 = Eigen::VectorXd::Ones(n);
  Eigen::VectorXd u1(n);
  for (int i = 0; i < n; ++i) u1[i] = i;
  Eigen::VectorXd v0(n);
  Eigen::VectorXd v1(n);
  if (p.detrend == Detrend::kEndPoints) {
    v0.setZero();
    v0[0] = 1.0;
    v1.setZero();
    v1[0] = -1.0 / (n - 1);
    v1[n - 1] = 1.0 / (n - 1);
  } else {
    // Least squares: offset = mean(y) − slope·mean(i), slope = Σ(i − ī)y_i / Σ(i − ī)².
    const double mean_i = 0.5 * (n - 1);
    double sxx = 0.0;
    for (int i = 0; i < n; ++i) sxx += (i - mean_i) * (i - mean_i);
    for (int i = 0; i < n; ++i) {
      v1[i] = (i - mean_i) / sxx;
      v0[i] = 1.0 / n - mean_i * v1[i];
    }
  }
  const std::vector<Complex> fu0 = ForwardDft(Extend(u0, p.ends));
  const std::vector<Complex> fu1 = ForwardDft(Extend(u1, p.ends));
  std::vector<Complex> pad0(p.m, Complex(0.0, 0.0));
  std::vector<Complex> pad1(p.m, Complex(0.0, 0.0));
  for (int i = 0; i < n; ++i) {
    pad0[i] = v0[i];
    pad1[i] = v1[i];
  }
  const std::vector<Complex> fv0 = ForwardDft(pad0);
  const std::vector<Complex> fv1 = ForwardDft(pad1);
  for (int k = 0; k < p.m; ++k) {
    const double c = (fu0[k] * std::conj(fv0[k]) + fu1[k] * std::conj(fv1[k])).real() / p.m;
    terms.per_bin[OneSided(k, p.m)] -= c;
  }
  return terms;
}

double SmootherTrace(const Prepared& p, const std::vector<double>& gain) {
  const TraceTerms terms = SmootherTraceTerms(p);
  double trace = terms.base;
  for (size_t j = 0; j < terms.per_bin.size(); ++j) trace += gain[j] * terms.per_bin[j];
  return trace;
}

int FirstPersistentCrossing(const std::vector<double>& snr, int run) {
  const int size = static_cast<int>(snr.size());
  // Prefix sums for the window means.
  std::vector<double> prefix(size + 1, 0.0);
  for (int j = 0; j < size; ++j) prefix[j + 1] = prefix[j] + snr[j];
  for (int j = 1; j < size; ++j) {
    if (snr[j] >= 1.0) continue;
    const int end = std::min(size, j + run);
    if ((prefix[end] - prefix[j]) / (end - j) < 1.0) return j;
  }
  return size;
}

int PersistenceRun(double fraction, int half) {
  return std::max(1, static_cast<int>(std::lround(fraction * half)));
}

Curve OneSidedCurve(const Prepared& p, const char* name, const char* y_label,
                    const std::vector<double>& values) {
  Curve c;
  c.name = name;
  c.x_label = "frequency_hz";
  c.y_label = y_label;
  c.x.resize(values.size());
  for (size_t j = 0; j < values.size(); ++j) c.x[j] = static_cast<double>(j) * p.fs / p.m;
  c.y = values;
  return c;
}

}  // namespace kt::smoothing::internal
