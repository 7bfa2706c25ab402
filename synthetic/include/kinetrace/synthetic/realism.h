// Image-formation presets of `kinetrace synth`: documented parameter sets for the kinds of camera
// a lab films with. Every parameter a preset sets can also be set alone (after the preset).
#pragma once

#include <string>

#include "kinetrace/synthetic/session_writer.h"

namespace kt::synthetic {

enum class Realism {
  // Today's renderer at its ideal: global shutter, no motion blur, Gaussian noise σ 2 DN, optics
  // blur σ 0.8 px, no compression choice (the footage format as given). For regression.
  kIdeal,
  // A lab's machine-vision or well-set consumer cameras: global shutter, 2 ms exposure, f/4
  // focused at 3 m (3.45 µm pixels), 85 % corner illumination, 10 000 e⁻ full well, 3 e⁻ read
  // noise, gain 2, 10-bit ADC, no flicker, H.264 at 8 Mbit/s, textured room, optics blur 0.6 px.
  kLab,
  // A USB webcam: rolling shutter 30 µs per row, 8 ms exposure, 30 fps, f/2 focused at 2.5 m
  // (2 µm pixels), 60 % corner illumination, 6 000 e⁻ full well, 2.5 e⁻ read noise, gain 4,
  // 10-bit ADC, 3 % per-frame gain flicker, H.264 at 2 Mbit/s, textured room, optics blur 0.9 px.
  kWebcam,
  // A phone: rolling shutter 25 µs per row, 4 ms exposure, 30 fps, f/1.8 focused at 3 m (1.4 µm
  // pixels), 50 % corner illumination, 5 000 e⁻ full well, 2 e⁻ read noise, gain 2, 10-bit ADC,
  // 2 % flicker, H.265 at 15 Mbit/s, textured room, optics blur 0.7 px.
  kPhone,
};

// "ideal", "lab", "webcam", "phone"; ParseRealism throws kt::Error (kUsage) naming them otherwise.
const char* ToString(Realism realism);
Realism ParseRealism(const std::string& name);

// Sets the preset's parameters in `o`: render (blur, noise), exposure, rolling shutter
// (scene.line_delay_s), scene.fps, lens, sensor, footage format and encoding, background.
// kIdeal leaves `o` as it is.
void ApplyRealism(Realism realism, SynthOptions* o);

// One line naming the image formation of `o`: shutter, exposure, lens, sensor or Gaussian noise,
// footage format and encoding, e.g. "rolling shutter 30 µs/row, 8 ms exposure, f/2 at 2.5 m, …".
std::string DescribeImageFormation(const SynthOptions& o);

}  // namespace kt::synthetic
