#include "kinetrace/synthetic/realism.h"

#include <algorithm>
#include <sstream>

#include "kinetrace/core/error.h"

namespace kt::synthetic {

const char* ToString(Realism realism) {
  switch (realism) {
    case Realism::kIdeal:
      return "ideal";
    case Realism::kLab:
      return "lab";
    case Realism::kWebcam:
      return "webcam";
    case Realism::kPhone:
      return "phone";
  }
  return "ideal";
}

Realism ParseRealism(const std::string& name) {
  for (Realism r : {Realism::kIdeal, Realism::kLab, Realism::kWebcam, Realism::kPhone}) {
    if (name == ToString(r)) return r;
  }
  throw Error::Usage("realism '" + name + "' is not one of ideal, lab, webcam, phone");
}

namespace {

struct Preset {
  double line_delay_s, exposure_s, fps;
  double f_number, focus_m, pitch_um, corner;
  double full_well, read_e, gain;
  int adc_bits;
  double flicker;
  vision::VideoCodec codec;
  double bitrate_bps;
  double blur_px;
};

Preset PresetOf(Realism r) {
  switch (r) {
    case Realism::kLab:
      return {
          0.0, 2e-3, 0.0, 4.0, 3.0, 3.45, 0.85, 10000, 3.0, 2.0, 10, 0.0, vision::VideoCodec::kH264,
          8e6, 0.6};
    case Realism::kWebcam:
      return {30e-6,
              8e-3,
              30.0,
              2.0,
              2.5,
              2.0,
              0.6,
              6000,
              2.5,
              4.0,
              10,
              0.03,
              vision::VideoCodec::kH264,
              2e6,
              0.9};
    case Realism::kPhone:
    default:
      return {25e-6,
              4e-3,
              30.0,
              1.8,
              3.0,
              1.4,
              0.5,
              5000,
              2.0,
              2.0,
              10,
              0.02,
              vision::VideoCodec::kH265,
              15e6,
              0.7};
  }
}

}  // namespace

void ApplyRealism(Realism realism, SynthOptions* o) {
  if (realism == Realism::kIdeal) return;
  const Preset p = PresetOf(realism);
  o->scene.line_delay_s = {p.line_delay_s};
  if (p.fps > 0.0) o->scene.fps = p.fps;
  o->exposure_s = p.exposure_s;
  o->exposure_samples = 5;
  o->calibration_motion_blur = true;
  o->render.blur_sigma_px = p.blur_px;
  o->lens.f_number = p.f_number;
  o->lens.focus_distance_m = p.focus_m;
  o->lens.pixel_pitch_um = p.pitch_um;
  o->lens.corner_illumination = p.corner;
  o->sensor.enabled = true;
  o->sensor.full_well_e = p.full_well;
  o->sensor.read_noise_e = p.read_e;
  o->sensor.gain = p.gain;
  o->sensor.adc_bits = p.adc_bits;
  o->sensor.flicker_sigma = p.flicker;
  o->format = vision::FootageFormat::kMp4;
  o->encoding.codec = p.codec;
  o->encoding.bitrate_bps = p.bitrate_bps;
  o->textured_background = true;
}

std::string DescribeImageFormation(const SynthOptions& o) {
  std::ostringstream s;
  const std::vector<double>& d = o.scene.line_delay_s;
  const double delay = d.empty() ? 0.0 : *std::max_element(d.begin(), d.end());
  if (delay > 0.0) {
    s << "rolling shutter " << FormatNumber(1e6 * delay) << " µs/row";
  } else {
    s << "global shutter";
  }
  if (o.exposure_s > 0.0 && o.exposure_samples > 1) {
    s << ", " << FormatNumber(1e3 * o.exposure_s) << " ms exposure";
  } else {
    s << ", no motion blur";
  }
  if (o.lens.defocus()) {
    s << ", f/" << FormatNumber(o.lens.f_number) << " at " << FormatNumber(o.lens.focus_distance_m)
      << " m";
  }
  if (o.lens.corner_illumination < 1.0) {
    s << ", corners at " << FormatNumber(100.0 * o.lens.corner_illumination) << " % light";
  }
  if (o.sensor.enabled) {
    s << ", sensor " << FormatNumber(o.sensor.full_well_e) << " e full well, "
      << FormatNumber(o.sensor.read_noise_e) << " e read noise, gain "
      << FormatNumber(o.sensor.gain) << ", " << o.sensor.adc_bits << "-bit";
    if (o.sensor.flicker_sigma > 0.0) {
      s << ", " << FormatNumber(100.0 * o.sensor.flicker_sigma) << " % flicker";
    }
  } else {
    s << ", Gaussian noise " << FormatNumber(o.render.noise_sigma_dn) << " DN";
  }
  s << ", " << vision::ToString(o.format);
  if (o.format == vision::FootageFormat::kMp4 && o.encoding.bitrate_bps > 0.0) {
    s << " " << vision::ToString(o.encoding.codec) << " "
      << FormatNumber(1e-6 * o.encoding.bitrate_bps) << " Mbit/s";
  }
  return s.str();
}

}  // namespace kt::synthetic
