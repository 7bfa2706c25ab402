// kinetrace::report — the self-contained HTML report of one pipeline run (report.html).
//
// The caller fills a ReportData with what its pipeline produced; every section is optional
// (an empty vector or an unset std::optional leaves the section out). WriteReportHtml turns it
// into ONE HTML file that works offline: uPlot (from the npm registry, inlined at build time),
// the report's own script and style, and the data as embedded JSON. The page makes no network
// requests (it carries a Content-Security-Policy forbidding them) and references no external
// address.
//
// Units: SI inside, as everywhere in kinetrace (positions m, velocities m/s, accelerations
// m/s², times s, frequencies Hz); image residuals in pixels; joint coordinates in the unit their
// Series names ("deg" or "m"). The page shows the unit strings given here.
//
// Size: every plotted series is rounded to ReportOptions::significant_digits and series longer
// than ReportOptions::max_points_per_series samples are decimated for display (every k-th sample
// from the first, k = ceil(n / max_points_per_series); the last sample is always kept). The
// numbers the caller computed (biases, RMS, verdicts, timings) are shown as given.
//
// In the browser the page sets, when it has rendered everything:
//   window.ktReport = {plots: <charts drawn>, expected: <charts the data calls for>, errors: [...]}
//   <body data-kt-status="ok|error" data-kt-plots="N" data-kt-expected="M" data-kt-errors="E">
// "ok" means every expected chart was drawn and no script error occurred.
#pragma once

#include <array>
#include <cstddef>
#include <limits>
#include <optional>
#include <string>
#include <vector>

namespace kt::report {

// "No value": NaN numbers are shown as gaps (series) or "–" (tables).
inline constexpr double kNoValue = std::numeric_limits<double>::quiet_NaN();

// One named curve. `values` are sampled at the abscissae of the section that holds it.
struct Series {
  std::string name;
  std::string unit;  // shown on the axis, e.g. "deg", "m"
  std::vector<double> values;
};

// ---- Reconstruction residuals ----

// Reprojection residual statistics of one camera (bias = mean residual vector).
struct CameraResidualStats {
  std::string camera;
  double bias_x_px = kNoValue;  // mean residual along image x, pixels
  double bias_y_px = kNoValue;  // mean residual along image y (down), pixels
  double rms_px = kNoValue;     // root mean square residual length, pixels
  std::size_t observations = 0;
};

// One grid cell of a camera's residual field.
struct ResidualFieldCell {
  double x_px = 0;  // cell centre, image pixels (origin top-left, y down)
  double y_px = 0;
  double mean_dx_px = 0;  // mean residual vector of the observations in the cell, pixels
  double mean_dy_px = 0;
  std::size_t observations = 0;
};

// The residual field of one camera: mean residual vectors on an image grid, drawn as arrows
// over a heat map of their length.
struct ResidualField {
  std::string camera;
  double image_width_px = 0;   // > 0
  double image_height_px = 0;  // > 0
  double cell_width_px = 0;    // > 0, grid spacing
  double cell_height_px = 0;   // > 0
  std::vector<ResidualFieldCell> cells;
};

// Residual autocorrelation against lag, with the ± tolerance band of white noise.
struct Autocorrelation {
  double lag_step_s = 0;       // > 0, time between consecutive lags (1 / frame rate)
  double tolerance = 0;        // >= 0, e.g. 1.96 / sqrt(N); drawn at +tolerance and -tolerance
  std::vector<Series> series;  // values[k] = autocorrelation at lag k * lag_step_s; unit unused
};

// ---- Smoothing ----

// Amplitude spectrum of one signal (one marker coordinate), with the chosen cutoff marked.
// Shown on a logarithmic amplitude axis (non-positive amplitudes are left out).
struct Spectrum {
  std::string name;                  // e.g. "RASI x"
  std::string unit = "m";            // unit of the amplitude
  std::vector<double> frequency_hz;  // strictly increasing
  std::vector<double> amplitude;     // same length
  double cutoff_hz = kNoValue;       // chosen cutoff; NaN = none marked
};

// Generalised cross-validation score against the smoothing parameter, with the choice marked.
// The parameter axis is logarithmic; so is the score axis when every score is positive.
struct GcvCurve {
  std::string name;
  std::string parameter_label = "smoothing parameter p";
  std::vector<double> parameter;  // strictly increasing, > 0
  std::vector<double> score;      // same length
  double chosen = kNoValue;       // chosen parameter; NaN = none marked
};

// Winter's residual analysis: RMS difference between the raw and the filtered signal against
// the cutoff frequency, with the straight line fitted to its high-frequency part (its intercept
// estimates the noise RMS) and the chosen cutoff.
struct ResidualAnalysisCurve {
  std::string name;
  std::string unit = "m";
  std::vector<double> cutoff_hz;     // strictly increasing
  std::vector<double> rms_residual;  // same length, in `unit`
  double line_intercept = kNoValue;  // fitted line: intercept + slope * f; NaN = no line
  double line_slope_per_hz = 0;
  double chosen_cutoff_hz = kNoValue;  // NaN = none marked
};

// ---- Trajectories and the model fit ----

// One marker (landmark): raw and smoothed positions, velocity and acceleration, each as
// [axis][frame] with axis 0, 1, 2 = x, y, z. An empty axis vector = not available; otherwise it
// has one value per time of the section.
struct MarkerTrajectory {
  std::string name;
  std::array<std::vector<double>, 3> raw;           // m
  std::array<std::vector<double>, 3> smoothed;      // m
  std::array<std::vector<double>, 3> velocity;      // m/s
  std::array<std::vector<double>, 3> acceleration;  // m/s²
};

// Raw vs smoothed trajectories with their derivatives; the page lets the reader pick the
// marker and the axis (three linked charts: position, velocity, acceleration).
struct Trajectories {
  std::vector<double> time_s;  // increasing
  std::vector<MarkerTrajectory> markers;
};

// Curves over a common time axis (joint coordinates, marker errors of the fit). One chart per
// distinct Series::unit (joint angles in deg and pelvis translations in m get one each).
struct TimeSeriesGroup {
  std::vector<double> time_s;  // increasing
  std::vector<Series> series;  // each with time_s.size() values
};

// ---- The decision stage, in words ----

struct Verdict {
  std::string subject;      // camera or landmark name
  std::string verdict;      // e.g. "random", "systematic", "insufficient data"
  std::string explanation;  // why, in words
};

struct Decision {
  std::string overall_verdict;  // e.g. "random" or "systematic"
  std::string summary;          // the decision in words (what it means, what happens next)
  std::vector<Verdict> cameras;
  std::vector<Verdict> landmarks;
};

struct StageTiming {
  std::string stage;   // e.g. "reconstruct"
  double seconds = 0;  // wall time
  std::string detail;  // e.g. "720 frames, 4 cameras"
};

// Everything the report can show. Empty vectors and unset optionals leave their section out.
struct ReportData {
  std::string title = "kinetrace report";
  std::string session;             // session name or file
  std::string generated;           // when / by what, as text
  std::vector<std::string> notes;  // free text shown at the top (e.g. why the run stopped)
  std::optional<Decision> decision;
  std::vector<CameraResidualStats> camera_residuals;     // one chart
  std::vector<ResidualField> residual_fields;            // one chart per camera
  std::optional<Autocorrelation> autocorrelation;        // one chart
  std::vector<Spectrum> spectra;                         // one chart each
  std::vector<GcvCurve> gcv_curves;                      // one chart each
  std::vector<ResidualAnalysisCurve> residual_analysis;  // one chart each
  std::optional<Trajectories> trajectories;              // three charts (when it has a marker)
  std::optional<TimeSeriesGroup> joint_angles;           // one chart per distinct unit
  std::optional<TimeSeriesGroup> marker_errors;          // one chart per distinct unit
  // The sync's agreement curves ([sync] auto): time_s holds the candidate offsets (s), one
  // series per camera (mean capped distance, px; NaN where too few points were shared).
  std::optional<TimeSeriesGroup> sync_agreement;  // one chart
  std::vector<StageTiming> timings;               // a table
};

struct ReportOptions {
  // Series longer than this are decimated for display (see the file comment). >= 2.
  std::size_t max_points_per_series = 2000;
  // Plotted numbers are rounded to this many significant digits (1..17).
  int significant_digits = 6;
};

// The number of charts the page draws for `data` (the "expected" count of window.ktReport).
std::size_t ExpectedPlotCount(const ReportData& data);

// The complete HTML document for `data`. Throws kt::Error (kBadInput) naming the section when
// the data is inconsistent (series lengths that differ from their abscissae, non-increasing
// abscissae, non-positive image or cell sizes, options out of range).
std::string RenderReportHtml(const ReportData& data, const ReportOptions& options = {});

// Renders `data` and writes it to `path` atomically (no half-written report). Throws kt::Error:
// kBadInput as RenderReportHtml (nothing written), kIo when the file cannot be written.
void WriteReportHtml(const std::string& path, const ReportData& data,
                     const ReportOptions& options = {});

}  // namespace kt::report
