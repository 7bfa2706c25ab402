// The observation table as sorted observations grouped into points (see diagnose_context.h).
#include <algorithm>
#include <tuple>

#include "diagnose_context.h"
#include "kinetrace/core/error.h"

namespace kt::reconstruct::internal {

void CollectObservations(const std::vector<ObservationRecord>& records, DiagnoseContext* ctx) {
  std::vector<Obs>& obs = ctx->obs;
  obs.clear();
  obs.reserve(records.size());
  for (std::size_t i = 0; i < records.size(); ++i) {
    const ObservationRecord& r = records[i];
    if (r.frame < 0 || r.frame >= ctx->nf || r.landmark < 0 || r.landmark >= ctx->nl ||
        r.camera < 0 || r.camera >= ctx->nc) {
      throw Error::BadInput("observations", "observation " + std::to_string(i + 1) +
                                                " refers to a frame, landmark or camera outside "
                                                "the landmarks and calibration");
    }
    if (!r.pixel.allFinite()) continue;
    Obs o;
    o.frame = r.frame;
    o.landmark = r.landmark;
    o.camera = r.camera;
    o.pixel = r.pixel;
    o.residual = r.residual;
    o.used = r.used && r.residual.allFinite();
    obs.push_back(o);
  }
  std::stable_sort(obs.begin(), obs.end(), [](const Obs& a, const Obs& b) {
    return std::tie(a.frame, a.landmark, a.camera) < std::tie(b.frame, b.landmark, b.camera);
  });
  // One observation per camera and point.
  obs.erase(std::unique(obs.begin(), obs.end(),
                        [](const Obs& a, const Obs& b) {
                          return a.frame == b.frame && a.landmark == b.landmark &&
                                 a.camera == b.camera;
                        }),
            obs.end());
  const long no = static_cast<long>(obs.size());
  std::vector<Point>& points = ctx->points;
  points.clear();
  for (long i = 0; i < no;) {
    long j = i;
    while (j < no && obs[j].frame == obs[i].frame && obs[j].landmark == obs[i].landmark) ++j;
    Point p;
    p.frame = obs[i].frame;
    p.landmark = obs[i].landmark;
    p.begin = static_cast<int>(i);
    p.end = static_cast<int>(j);
    for (long k = i; k < j; ++k) obs[k].point = static_cast<int>(points.size());
    points.push_back(p);
    i = j;
  }
}

}  // namespace kt::reconstruct::internal
