// Smoothing one file outside a session (`kinetrace smooth`): marker trajectories (C3D, TRC) or a
// plain signal table (CSV: first column time in s, each other column one signal), smoothed and
// differentiated with the smoothing library, written as C3D, TRC or CSV with an optional JSON
// report of the parameters chosen per signal.
#pragma once

#include <string>

#include "kinetrace/smoothing/trajectory_smoothing.h"

namespace kt::pipeline {

struct SmoothFileOptions {
  smoothing::SeriesSmoothingOptions series;
  // CSV signal tables only: the column holding positive sample weights (not smoothed itself).
  std::string weights_column;
  // C3D/TRC output only: also write positions and derivatives as a signal table to this .csv.
  std::string derivatives_out;
  // JSON report to write (empty: none): input, output, method, derivatives, gap settings and
  // per signal the chosen parameters and segments.
  std::string report;
};

struct SmoothFileResult {
  std::size_t signals = 0;  // signals (CSV) or markers (C3D/TRC) smoothed
  // A weights column was given but the method (a filter) does not use sample weights.
  bool weights_ignored = false;
};

// Reads `in`, smooths every signal (markers in parallel, options.series.threads) and writes
// `out` (and derivatives_out, report), each file atomically and only after smoothing succeeded.
// A CSV output of marker trajectories has columns t, then per marker and axis
// <marker>_<x|y|z>_<unit> and its derivatives <…>_d1 … _dK (in the file's unit per second^k);
// a CSV output of a signal table has t, NAME, NAME_d1 … NAME_dK.
// Throws kt::Error: kUsage for a signal table written as C3D/TRC, a weights column with marker
// files or one that does not exist, derivatives_out not ending in .csv; kBadInput naming `in`
// for non-increasing times, non-positive weights, no signal column; the readers' and smoothing
// library's errors.
SmoothFileResult SmoothFile(const std::string& in, const std::string& out,
                            const SmoothFileOptions& options);

}  // namespace kt::pipeline
