// Dual-pass (forward–backward, zero-lag) Butterworth low-pass filter (seed §IV-A, eq. 17), with
// scipy-compatible building blocks: the digital design of scipy.signal.butter, lfilter (direct
// form II transposed), lfilter_zi (steady-state initial conditions) and filtfilt (end padding,
// initial conditions scaled by the first/last padded sample).
//
// Cutoff convention. `order` n is the order of EACH pass, as in scipy's butter(n) run by
// filtfilt: the combined (dual-pass) gain is 1/(1+(ω/ωd)^(2n)) where ωd is the design cutoff
// (for the digital filter in pre-warped frequency: ω ∝ tan(π·f/fs)).
//   * correct_double_pass = false (default, scipy semantics): design cutoff = cutoff_hz; the
//     combined filter is at −6 dB (gain 1/2) at cutoff_hz.
//   * correct_double_pass = true (Winter's correction): design cutoff = cutoff_hz / C with
//     C = (√2 − 1)^(1/(2n)) (0.802 for n = 2), i.e. HIGHER than cutoff_hz, so that the combined
//     −3 dB point (gain 1/√2) of the dual pass lies at cutoff_hz. This is the division in Hz
//     that Winter and Challis 1999 use; it is exact for the analog prototype and, through the
//     bilinear warping, approximate in the digital filter: the true combined −3 dB point lies
//     above cutoff_hz, for n = 2 by ≤ 0.5 % up to fs/20 and 7 % at fs/5 (more for n = 1; table
//     in docs/decisions.md, "Butterworth double-pass correction").
// All frequencies are in Hz, times in seconds.
#pragma once

#include <Eigen/Core>

#include "kinetrace/smoothing/signal.h"

namespace kt::smoothing {

// How FiltFilt extends the signal at both ends before filtering (scipy's `padtype`).
enum class Padding {
  kOdd,       // 2·x[0] − x[k] (scipy's default, MATLAB's filtfilt)
  kEven,      // x[k] (mirror without repeating the end sample)
  kConstant,  // x[0]
  kNone,      // no padding (pad length forced to 0)
};

// The number of samples FiltFilt pads at each end.
enum class PadLength {
  kScipy,   // 3·max(len(a), len(b))        (scipy.signal.filtfilt's default)
  kMatlab,  // 3·(max(len(a), len(b)) − 1)  (MATLAB's filtfilt, Challis 1999)
};

// An extension of the signal applied BEFORE the filtfilt-internal padding (and removed after
// filtering), as Challis 1999 does to improve the ends.
enum class Extension {
  kNone,
  // Point-symmetric reflection about each end sample: 2·y[0] − y[k], k = 1..m (and likewise at
  // the end), m = ExtensionSamples(N, extension_fraction).
  kPointSymmetric,
  // A least-squares polynomial of degree `polynomial_degree` fitted to the first (last)
  // `polynomial_fit_samples` samples, evaluated at the m samples before the start (after the end).
  kPolynomial,
};

// Transfer function b(z)/a(z) with a[0] = 1, coefficients in increasing powers of z⁻¹.
struct ButterworthCoefficients {
  Eigen::VectorXd b;
  Eigen::VectorXd a;
};

// Second-order sections, one per row [b0 b1 b2 a0 a1 a2] with a0 = 1 (scipy's `sos` layout);
// the filter is the cascade of the rows.
using SosMatrix = Eigen::Matrix<double, Eigen::Dynamic, 6, Eigen::RowMajor>;

struct ButterworthOptions {
  int order = 2;           // order of EACH pass, ≥ 1
  double cutoff_hz = 0.0;  // required, > 0; see the cutoff convention above
  bool correct_double_pass = false;
  Padding padding = Padding::kOdd;
  PadLength pad_length = PadLength::kScipy;
  int pad_length_samples = -1;  // ≥ 0 overrides pad_length
  Extension extension = Extension::kNone;
  double extension_fraction = 0.3;  // m = round(fraction·N), but 3 when N ≤ 20
  int polynomial_degree = 2;        // for Extension::kPolynomial
  int polynomial_fit_samples = 10;  // for Extension::kPolynomial (clamped to N; > degree)
  // Number of derivatives to return (0, 1, 2, ...), by central differences (finite_difference.h).
  int derivatives = 0;
  // With an Extension: differentiate the filtered EXTENDED signal, then cut the extension
  // (Challis: better ends). false: cut first, then differentiate (one-sided at the ends).
  bool differentiate_before_unpadding = true;
  // Filter as a cascade of second-order sections (like scipy's sosfiltfilt) instead of the
  // transfer function b/a. Same filter; numerically robust for high orders and low cutoffs
  // (the b/a form loses ~1e-10 already at order 6, fc = 0.04·fs). The default b/a path is the
  // scipy butter + filtfilt reference.
  bool second_order_sections = false;
};

// What ButterworthFilter did.
struct ButterworthReport {
  ButterworthCoefficients coefficients;
  double cutoff_hz = 0.0;         // as requested
  double design_cutoff_hz = 0.0;  // what the single-pass design used
  int extension_samples = 0;      // samples added at each end by the Extension
  int pad_samples = 0;            // samples FiltFilt padded at each end (on top of the extension)
  // Combined dual-pass gain |H(f)|² for f in [0, fs/2] (257 points): x "frequency_hz", y "gain".
  Curve gain;
};

// C = (√2 − 1)^(1/(2n)): the factor by which the dual-pass correction divides the cutoff.
double DoublePassCorrection(int order);

// The single-pass design cutoff: cutoff_hz, or cutoff_hz / DoublePassCorrection(order) with the
// correction. Usage error when cutoff_hz ≤ 0, the sample rate ≤ 0, or the result is ≥ fs/2.
double DesignCutoffHz(double cutoff_hz, double sample_rate_hz, int order, bool correct_double_pass);

// Digital Butterworth low-pass of order n with −3 dB (single-pass) cutoff cutoff_hz, designed as
// scipy.signal.butter(n, cutoff_hz, fs=sample_rate_hz) does: analog prototype poles
// exp(iπ(2k+n+1)/(2n)), pre-warped cutoff 2fs·tan(π·cutoff/fs), bilinear transform (all zeros
// at z = −1), unit gain at DC. Errors: kt::Error::Usage for order < 1 or > 20, sample rate ≤ 0,
// cutoff ≤ 0 or ≥ Nyquist (fs/2).
ButterworthCoefficients DesignButterworth(int order, double cutoff_hz, double sample_rate_hz);

// Filters x with b/a (a[0] ≠ 0; both normalised by a[0]) in direct form II transposed, like
// scipy.signal.lfilter. zi: initial state of length max(len a, len b) − 1 (empty = zeros);
// zf (optional) receives the final state. Usage error on empty b/a, a[0] = 0, wrong zi size.
Eigen::VectorXd LFilter(const Eigen::VectorXd& b, const Eigen::VectorXd& a,
                        const Eigen::VectorXd& x, const Eigen::VectorXd& zi = Eigen::VectorXd(),
                        Eigen::VectorXd* zf = nullptr);

// Steady-state initial state for a unit step input (scipy.signal.lfilter_zi): the zi for which
// LFilter(b, a, ones) starts at its steady state. Length max(len a, len b) − 1.
Eigen::VectorXd LFilterZi(const Eigen::VectorXd& b, const Eigen::VectorXd& a);

// Samples padded per end for a convention: 3·max(len) or 3·(max(len) − 1).
int PadLengthSamples(PadLength convention, const Eigen::VectorXd& b, const Eigen::VectorXd& a);

// Forward–backward filtering like scipy.signal.filtfilt(b, a, x, padtype, padlen) (method
// 'pad'): pad `pad_samples` samples at each end (−1 = scipy's default 3·max(len a, len b);
// forced to 0 with Padding::kNone), run LFilter forward with zi·(first padded sample), then
// backward with zi·(last forward output), and cut the padding. Usage error when
// x.size() ≤ pad_samples (the message says how many samples are needed).
Eigen::VectorXd FiltFilt(const Eigen::VectorXd& b, const Eigen::VectorXd& a,
                         const Eigen::VectorXd& x, Padding padding = Padding::kOdd,
                         int pad_samples = -1);

// The extension length m for N samples: 3 when N ≤ 20, else round(fraction·N).
int ExtensionSamples(int n, double fraction);

// y with m samples added at each end by the given extension (kNone: a copy). Usage error when
// the extension cannot be built (kPointSymmetric needs N > m; kPolynomial needs
// polynomial_fit_samples (clamped to N) > degree).
Eigen::VectorXd ExtendEnds(const Eigen::VectorXd& y, Extension extension, int m,
                           int polynomial_degree = 2, int polynomial_fit_samples = 10);

// Dual-pass Butterworth low-pass of y sampled at sample_rate_hz, with the options above: extend,
// FiltFilt, differentiate (before or after cutting the extension), cut. Returns the N smoothed
// samples and the requested derivatives (unit/s^k). Usage errors: bad order/cutoff (see
// DesignButterworth and DesignCutoffHz), signal too short for extension + padding (says what
// is needed), negative derivatives.
SmoothedSignal ButterworthFilter(const Eigen::VectorXd& y, double sample_rate_hz,
                                 const ButterworthOptions& options,
                                 ButterworthReport* report = nullptr);

// The same Butterworth design as second-order sections: one section per conjugate pole pair
// (zeros −1, −1) plus, for odd orders, a first-order section [k 1·k 0 | 1 −p 0]; the gain is
// in the first section; sections ordered by increasing pole radius. Errors as
// DesignButterworth.
SosMatrix DesignButterworthSos(int order, double cutoff_hz, double sample_rate_hz);

// Steady-state initial states of the cascade for a unit step (scipy.signal.sosfilt_zi): row s
// = LFilterZi of section s times the DC gain of the sections before it. Size sections × 2.
Eigen::Matrix<double, Eigen::Dynamic, 2, Eigen::RowMajor> SosFiltZi(const SosMatrix& sos);

// Forward–backward filtering through the cascade like scipy.signal.sosfiltfilt (padding as
// FiltFilt; pad_samples −1 = scipy's default 3·(2·sections + 1 − min(#b2 = 0, #a2 = 0)), which
// equals 3·(order + 1) for a Butterworth design). Usage error for an empty sos, a0 = 0, or
// x.size() ≤ pad_samples.
Eigen::VectorXd SosFiltFilt(const SosMatrix& sos, const Eigen::VectorXd& x,
                            Padding padding = Padding::kOdd, int pad_samples = -1);

// Combined (dual-pass) gain |H(e^{iω})|² of b/a at frequency f (Hz).
double DualPassGain(const ButterworthCoefficients& c, double frequency_hz, double sample_rate_hz);

}  // namespace kt::smoothing
