// Uses the installed headers and library: builds trajectories, writes and reads a TRC file.
#include <cstdio>
#include <string>

#include "kinetrace/core/io/trc.h"
#include "kinetrace/core/marker_trajectories.h"

int main(int argc, char** argv) {
  if (argc != 2) return 2;
  kt::MarkerTrajectories d(2, {"M1"}, kt::TimeBase::Constant(100.0));
  d.SetSample(0, 0, {0.1, 0.2, 0.3});
  d.SetSample(1, 0, {0.4, 0.5, 0.6});
  d.set_source_unit(kt::LengthUnit::kMillimetre);
  kt::WriteTrc(argv[1], d);
  const kt::MarkerTrajectories back = kt::ReadTrc(argv[1]);
  const bool ok = back.num_frames() == 2 && back.marker_names()[0] == "M1" &&
                  (back.position(1, 0) - d.position(1, 0)).norm() < 1e-9;
  std::printf("consumer: %s\n", ok ? "ok" : "MISMATCH");
  return ok ? 0 : 1;
}
