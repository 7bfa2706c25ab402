// AprilTag detection on rendered 720p footage: the TagTracker against plain libapriltag
// (decimation 1 and 2, kinetrace's full-resolution refinement in both) on the same clip — one
// camera of the synthetic walking scene (1 s at 60 fps, textured backdrop, segment bodies, blur
// σ 0.8 px, noise 2 DN, 8 cm tags), rendered once into memory.
// Counters: ms_per_frame (one core), recall (truth-visible tags found), bias_px (the larger
// |mean signed corner error| of x and y) and rms_px (2-D RMS corner error) against the exact
// projections.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cmath>

#include "../tests/vision/rendered_clip.h"
#include "kinetrace/calib/detection.h"
#include "kinetrace/vision/tag_template_refine.h"
#include "kinetrace/vision/tag_tracker.h"

namespace {

using kt::testing::ClipScore;
using kt::testing::RenderedClip;

const RenderedClip& Clip() {
  static const RenderedClip clip = [] {
    kt::testing::ClipOptions o;
    o.seconds = 1.0;
    o.threads = 2;
    return kt::testing::RenderClip(o);
  }();
  return clip;
}

using Detections = std::vector<std::vector<kt::vision::TagDetection>>;

// Plain libapriltag at decimation 1 (edge-refined) on every frame of the clip, computed once.
const Detections& Decimate1() {
  static const Detections d = [] {
    const RenderedClip& clip = Clip();
    const kt::vision::AprilTagDetector detector("tag36h11");
    Detections out(clip.frames.size());
    for (std::size_t f = 0; f < clip.frames.size(); ++f) {
      const auto& im = clip.frames[f];
      out[f] = detector.Detect(im.pixels.data(), im.width, im.height, im.width);
    }
    return out;
  }();
  return d;
}

void Report(benchmark::State& state, const Detections& out) {
  const RenderedClip& clip = Clip();
  // Fraction of the (frame, tag) found by plain decimation 1 that `out` finds too.
  const Detections& d1 = Decimate1();
  long in_d1 = 0, also = 0;
  for (std::size_t f = 0; f < out.size() && f < d1.size(); ++f) {
    for (const kt::vision::TagDetection& a : d1[f]) {
      ++in_d1;
      also += std::any_of(out[f].begin(), out[f].end(),
                          [&](const kt::vision::TagDetection& b) { return b.id == a.id; });
    }
  }
  state.counters["recall_vs_dec1"] = in_d1 > 0 ? static_cast<double>(also) / in_d1 : 0.0;
  ClipScore s;
  for (std::size_t f = 0; f < out.size(); ++f) kt::testing::ScoreFrame(clip.truth[f], out[f], &s);
  s = kt::testing::FinishScore(s);
  const double frames = static_cast<double>(clip.frames.size());
  state.counters["ms_per_frame"] = benchmark::Counter(
      frames * 1e-3, benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
  state.counters["recall"] = s.recall();
  state.counters["bias_px"] = std::max(std::abs(s.bias_x), std::abs(s.bias_y));
  state.counters["rms_px"] = s.rms;
  state.counters["spurious"] = static_cast<double>(s.spurious);
}

// The timed loop of the tracker benchmarks: the clip through a tracker with options `o` (built
// once, as the plain detectors), reset at each iteration; its detections per frame into `out`.
// Returns the tracker's stats of the last iteration.
kt::vision::TagTracker::Stats TrackClip(benchmark::State& state,
                                        const kt::vision::TagTrackerOptions& o, Detections* out) {
  const RenderedClip& clip = Clip();
  out->assign(clip.frames.size(), {});
  kt::vision::TagTracker::Stats stats;
  kt::vision::TagTracker tracker("tag36h11", o);
  for (auto _ : state) {
    tracker.Reset();
    for (std::size_t f = 0; f < clip.frames.size(); ++f) {
      const auto& im = clip.frames[f];
      (*out)[f] = tracker.Track(im.pixels.data(), im.width, im.height, im.width);
    }
    benchmark::DoNotOptimize(out->data());
    stats = tracker.stats();
  }
  return stats;
}

void BM_DetectVideo720p(benchmark::State& state) {
  const RenderedClip& clip = Clip();
  Detections out;
  kt::vision::TagTrackerOptions o;
  if (state.range(0) > 0) o.redetect_interval = static_cast<int>(state.range(0));
  if (state.range(1) != 0) o.region_search_interval = static_cast<int>(std::abs(state.range(1)));
  if (state.range(1) > 0) o.fit_predicted = false;  // libapriltag on every region each frame
  if (state.range(1) < 0) o.fit_predicted = true;   // pattern fit at the prediction first
  if (state.range(2) > 0) o.roi_padding_fraction = 0.01 * static_cast<double>(state.range(2));
  const kt::vision::TagTracker::Stats stats = TrackClip(state, o, &out);
  Report(state, out);
  const double frames = static_cast<double>(clip.frames.size());
  state.counters["full_passes"] = static_cast<double>(stats.full_frame_passes);
  state.counters["regions_per_frame"] = static_cast<double>(stats.regions) / frames;
  state.counters["region_px_per_frame"] = static_cast<double>(stats.region_pixels) / frames;
}

// The tracker's two means of finding tags through blur, each on and off. Arguments: libapriltag's
// sharpening × 10 (TagTrackerOptions::sharpening; 30 = the default) and pattern_search_frames
// (10 = the default); {0, 0} is the tracker before either.
void BM_DetectVideo720pThroughBlur(benchmark::State& state) {
  Detections out;
  kt::vision::TagTrackerOptions o;
  o.sharpening = 0.1 * static_cast<double>(state.range(0));
  o.pattern_search_frames = static_cast<int>(state.range(1));
  const kt::vision::TagTracker::Stats stats = TrackClip(state, o, &out);
  Report(state, out);
  state.counters["searched"] = static_cast<double>(stats.searched);
}

// Plain libapriltag (one thread, kinetrace's edge refinement) on every frame.
void DetectEveryFrame(benchmark::State& state, const kt::vision::AprilTagOptions& o) {
  const RenderedClip& clip = Clip();
  const kt::vision::AprilTagDetector detector("tag36h11", o);
  std::vector<std::vector<kt::vision::TagDetection>> out(clip.frames.size());
  for (auto _ : state) {
    for (std::size_t f = 0; f < clip.frames.size(); ++f) {
      const auto& im = clip.frames[f];
      out[f] = detector.Detect(im.pixels.data(), im.width, im.height, im.width);
    }
    benchmark::DoNotOptimize(out.data());
  }
  Report(state, out);
}

// Arguments: quad_decimate, sharpening × 10 (AprilTagOptions::sharpening).
void BM_DetectVideo720pLibapriltag(benchmark::State& state) {
  kt::vision::AprilTagOptions o;
  o.quad_decimate = static_cast<double>(state.range(0));
  o.sharpening = 0.1 * static_cast<double>(state.range(1));
  DetectEveryFrame(state, o);
}

// Plain decimation 1 with the tracker's libapriltag setting qtp.min_white_black_diff = 40.
void BM_DetectVideo720pDecimate1WhiteBlack40(benchmark::State& state) {
  kt::vision::AprilTagOptions o;
  o.min_white_black_diff = 40;
  DetectEveryFrame(state, o);
}

// The whole-pattern fit alone (vision::TagTemplateRefiner) on every tag that plain decimation 1
// (edge-refined) finds in the clip; the detections are made once, outside the timing. Counters:
// us_per_tag (CPU, one core), refined (fraction of the tags accepted), bias_px / rms_px of the
// refined corners (a rejected fit keeps the edge-refined corners) against the exact projections.
void BM_TagTemplateRefine(benchmark::State& state) {
  const RenderedClip& clip = Clip();
  const Detections& detected = Decimate1();
  const kt::vision::TagTemplateRefiner refiner("tag36h11");
  std::vector<std::vector<kt::vision::TagDetection>> out = detected;
  long tags = 0, refined = 0;
  for (auto _ : state) {
    tags = 0;
    refined = 0;
    for (std::size_t f = 0; f < clip.frames.size(); ++f) {
      const auto& im = clip.frames[f];
      for (std::size_t i = 0; i < detected[f].size(); ++i) {
        out[f][i].corners = detected[f][i].corners;
        refined += refiner.Refine(im.pixels.data(), im.width, im.height, im.width, out[f][i].id,
                                  &out[f][i].corners)
                       ? 1
                       : 0;
        ++tags;
      }
    }
    benchmark::DoNotOptimize(out.data());
  }
  Report(state, out);
  state.counters["us_per_tag"] = benchmark::Counter(
      static_cast<double>(tags) * 1e-6,
      benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
  state.counters["refined"] = static_cast<double>(refined) / std::max(1L, tags);
}

// Arguments: redetect_interval (0 = the default, 30); region_search_interval (0 = the defaults:
// fit_predicted, regions every 3rd frame; 1 = fit_predicted off: libapriltag searches every
// region each frame; −k = fit_predicted with regions every k frames); roi_padding_fraction in
// percent (0 = the default, 3.0).
// {10, -1, 35} are the defaults of two changes ago.
BENCHMARK(BM_DetectVideo720p)
    ->ArgNames({"redetect_interval", "region_search_interval", "roi_padding_pct"})
    ->Args({0, 0, 0})
    ->Args({0, 1, 0})
    ->Args({0, -1, 0})
    ->Args({0, -2, 0})
    ->Args({0, -3, 0})
    ->Args({0, -8, 0})
    ->Args({0, 0, 200})
    ->Args({10, -1, 35})
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_DetectVideo720pDecimate1WhiteBlack40)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_DetectVideo720pThroughBlur)
    ->ArgNames({"sharpening_x10", "pattern_search_frames"})
    ->Args({0, 0})
    ->Args({30, 0})
    ->Args({0, 10})
    ->Args({30, 10})
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_DetectVideo720pLibapriltag)
    ->ArgNames({"quad_decimate", "sharpening_x10"})
    ->Args({1, 0})
    ->Args({1, 30})
    ->Args({2, 0})
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_TagTemplateRefine)->Unit(benchmark::kMillisecond);

}  // namespace
