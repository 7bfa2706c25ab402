// The image libapriltag segments and decodes, sharpened: an unsharp mask that restores some of the
// contrast that optics, motion blur and compression take from small tags' thin white ring and
// data cells, so that more of them form quads and decode. Corners are always refined on the
// original image (RefineTagCorners, TagTemplateRefiner), never on this one.
//
// Value at pixel (x, y):  s = v + amount · (v − B),  B = the 5 × 5 binomial blur of the image
// ((1 4 6 4 1)/16 along each axis, σ = 1 px; coordinates outside the image clamped to its border),
// rounded to the nearest integer and clamped to 0…255. Integer blur, one float multiply-add per
// pixel: the same bytes on every machine and thread count.
//
// Images: 8-bit grey, row-major, row stride in bytes ≥ width, only read.
#pragma once

#include <cstdint>
#include <vector>

namespace kt::vision {

// Writes the sharpened rectangle [x0, x0 + rw) × [y0, y0 + rh) of the image (clipped to it) to
// `out` (rw' × rh' bytes, row stride rw', for the clipped size; empty when nothing is left). The
// blur reads the image around the rectangle, so a crop is sharpened exactly as the same pixels of
// the whole image are. amount ≥ 0 (0 copies the rectangle). kt::Error (kUsage) for a null buffer
// with a non-empty image, stride < width, or an amount that is negative or not finite.
void SharpenForDetection(const std::uint8_t* gray, int width, int height, int stride, int x0,
                         int y0, int rw, int rh, double amount, std::vector<std::uint8_t>* out);

}  // namespace kt::vision
