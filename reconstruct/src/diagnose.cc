// The decision stage (see diagnose.h): held-out residuals, joint camera corrections, residual
// field, time offsets, landmark whiteness and noise, rigid distances, windows.
#include "kinetrace/reconstruct/diagnose.h"

#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <numbers>
#include <set>

#include "diagnose_internal.h"
#include "kinetrace/core/error.h"
#include "kinetrace/core/parallel.h"

namespace kt::reconstruct {
namespace {

using internal::ChiSquareUpperQuantile;
using internal::NormalUpperQuantile;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kRadToDeg = 180.0 / std::numbers::pi;

std::string Fmt(const char* format, double a, double b = 0.0, double c = 0.0) {
  char buf[256];
  std::snprintf(buf, sizeof buf, format, a, b, c);
  return buf;
}

// Observations and points per ParallelFor chunk: fixed, so results do not depend on the thread
// count.
constexpr long kChunk = 256;

struct Obs {
  int frame = 0, landmark = 0, camera = 0;
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();
  Eigen::Vector2d residual = Eigen::Vector2d::Constant(kNaN);  // from the table
  Eigen::Vector2d velocity = Eigen::Vector2d::Constant(kNaN);  // px/s
  Eigen::Vector2d held_out = Eigen::Vector2d::Constant(kNaN);
  // held_out whitened by its predictive covariance (1 + J_c H⁻¹ J_cᵀ in units of σ²).
  Eigen::Vector2d held_out_white = Eigen::Vector2d::Constant(kNaN);
  bool used = false;
  bool inlier = false;   // finite residual within the outlier bound (for the estimates)
  bool outlier = false;  // robust outlier count (held-out residual)
  // Of a point seen by two cameras (no held-out residual): tested by the pair's triangulation
  // residual, and a gross error of either camera.
  bool pair_tested = false, pair_outlier = false;
  int point = -1;  // index of its (frame, landmark)
};

struct Point {
  int frame = 0, landmark = 0;
  int begin = 0, end = 0;  // range in the sorted observations
};

// Cluster-robust mean of 2-D values with clusters given by increasing ids: mean, covariance of
// the mean, count.
struct ClusterMean {
  Eigen::Vector2d sum = Eigen::Vector2d::Zero();
  long n = 0;
  std::vector<std::pair<Eigen::Vector2d, long>> clusters;
  int last_id = -1;
  void Add(int id, const Eigen::Vector2d& v) {
    if (id != last_id || clusters.empty()) {
      clusters.push_back({Eigen::Vector2d::Zero(), 0});
      last_id = id;
    }
    clusters.back().first += v;
    ++clusters.back().second;
    sum += v;
    ++n;
  }
  Eigen::Vector2d Mean() const {
    return n > 0 ? Eigen::Vector2d(sum / n) : Eigen::Vector2d::Zero();
  }
  Eigen::Matrix2d Covariance() const {
    Eigen::Matrix2d v = Eigen::Matrix2d::Zero();
    const std::size_t g = clusters.size();
    if (n == 0 || g < 2) return Eigen::Matrix2d::Constant(kNaN);
    const Eigen::Vector2d m = Mean();
    for (const auto& [s, k] : clusters) {
      const Eigen::Vector2d d = s - static_cast<double>(k) * m;
      v += d * d.transpose();
    }
    return v / (static_cast<double>(n) * n) * (static_cast<double>(g) / (g - 1.0));
  }
  // mᵀ V⁻¹ m.
  double Chi2() const {
    const Eigen::Matrix2d v = Covariance();
    if (!v.allFinite() || !(v.determinant() > 0.0)) return 0.0;
    const Eigen::Vector2d m = Mean();
    return m.dot(v.ldlt().solve(m));
  }
};

// Parsed tag landmark name `<segment>_<id>_<k>` (k = c, 0..3).
struct TagName {
  bool ok = false;
  std::string segment, tag;  // tag = "<segment>_<id>"
  int corner = -1;           // -1 = centre
};
TagName ParseTagName(const std::string& name) {
  TagName t;
  const auto last = name.rfind('_');
  if (last == std::string::npos || last == 0 || last + 2 != name.size()) return t;
  const char k = name[last + 1];
  if (k == 'c') {
    t.corner = -1;
  } else if (k >= '0' && k <= '3') {
    t.corner = k - '0';
  } else {
    return t;
  }
  const std::string tag = name.substr(0, last);
  const auto prev = tag.rfind('_');
  if (prev == std::string::npos || prev == 0 || prev + 1 == tag.size()) return t;
  for (std::size_t i = prev + 1; i < tag.size(); ++i) {
    if (tag[i] < '0' || tag[i] > '9') return t;
  }
  t.ok = true;
  t.segment = tag.substr(0, prev);
  t.tag = tag;
  return t;
}

// Gauss–Newton from x over the given observations (≥ 2), `iterations` steps; `h` receives
// Σ JᵀJ at the last linearisation.
bool Refine(const Rig& rig, const Obs* const* obs, int n, Eigen::Vector3d* x, int iterations,
            Eigen::Matrix3d* hessian) {
  for (int it = 0; it < iterations; ++it) {
    Eigen::Matrix3d& h = *hessian;
    h.setZero();
    Eigen::Vector3d g = Eigen::Vector3d::Zero();
    for (int i = 0; i < n; ++i) {
      Eigen::Matrix<double, 2, 3> j;
      const auto px = rig.camera(obs[i]->camera).Project(*x, &j);
      if (!px) return false;
      h += j.transpose() * j;
      g += j.transpose() * (obs[i]->pixel - *px);
    }
    const Eigen::Vector3d step = h.ldlt().solve(g);
    if (!step.allFinite()) return false;
    *x += step;
    if (step.norm() < 1e-10) break;
  }
  return true;
}

double Median(std::vector<double> v) {
  if (v.empty()) return kNaN;
  const auto mid = v.begin() + v.size() / 2;
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

}  // namespace

Diagnosis Diagnose(const Rig& rig, const MarkerTrajectories& lm,
                   const std::vector<ObservationRecord>& records, double tag_size_m,
                   const DiagnoseOptions& opt) {
  const auto t_start = std::chrono::steady_clock::now();
  if (!(opt.false_alarm_rate > 0.0 && opt.false_alarm_rate < 1.0))
    throw Error::Usage("diagnose: false_alarm_rate must be in (0, 1)");
  if (opt.grid_cells < 1 || opt.grid_cells > 64)
    throw Error::Usage("diagnose: grid_cells must be in 1..64");
  if (!(opt.outlier_sigma > 1.0)) throw Error::Usage("diagnose: outlier_sigma must be > 1");
  if (opt.min_outlier_points < 1) throw Error::Usage("diagnose: min_outlier_points must be >= 1");
  if (!(opt.outlier_floor_px >= 0.0) || !(opt.distance_floor_m >= 0.0) ||
      !(opt.explained_floor_px >= 0.0)) {
    throw Error::Usage(
        "diagnose: outlier_floor_px, distance_floor_m and explained_floor_px must be >= 0");
  }
  const int nc = static_cast<int>(rig.size());
  const int nl = static_cast<int>(lm.num_markers());
  const int nf = static_cast<int>(lm.num_frames());
  const double fps = lm.time_base().rate_hz();
  if (nc < 2) throw Error::Usage("diagnose: the rig needs at least 2 cameras");
  if (!(fps > 0.0)) throw Error::BadInput("landmarks", "no frame rate");
  const int threads = ResolveThreads(opt.threads);

  // ---- observations sorted by (frame, landmark, camera), grouped into points.
  std::vector<Obs> obs;
  obs.reserve(records.size());
  for (std::size_t i = 0; i < records.size(); ++i) {
    const ObservationRecord& r = records[i];
    if (r.frame < 0 || r.frame >= nf || r.landmark < 0 || r.landmark >= nl || r.camera < 0 ||
        r.camera >= nc) {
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
  std::vector<Point> points;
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
  const int np = static_cast<int>(points.size());

  // ---- tracks (landmark, camera, frame): image velocities by central differences.
  std::vector<int> track(no);
  for (long i = 0; i < no; ++i) track[i] = static_cast<int>(i);
  std::sort(track.begin(), track.end(), [&](int a, int b) {
    return std::tie(obs[a].landmark, obs[a].camera, obs[a].frame) <
           std::tie(obs[b].landmark, obs[b].camera, obs[b].frame);
  });
  auto same_track = [&](int a, int b) {
    return obs[a].landmark == obs[b].landmark && obs[a].camera == obs[b].camera;
  };
  for (long k = 0; k < no; ++k) {
    const int i = track[k];
    const int prev =
        k > 0 && same_track(track[k - 1], i) && obs[track[k - 1]].frame == obs[i].frame - 1
            ? track[k - 1]
            : -1;
    const int next =
        k + 1 < no && same_track(track[k + 1], i) && obs[track[k + 1]].frame == obs[i].frame + 1
            ? track[k + 1]
            : -1;
    if (prev >= 0 && next >= 0) {
      obs[i].velocity = (obs[next].pixel - obs[prev].pixel) * (0.5 * fps);
    } else if (next >= 0) {
      obs[i].velocity = (obs[next].pixel - obs[i].pixel) * fps;
    } else if (prev >= 0) {
      obs[i].velocity = (obs[i].pixel - obs[prev].pixel) * fps;
    }
  }

  // ---- robust noise from the triangulation residuals (dof 2n − 3 per point).
  double sigma_tri;
  {
    std::vector<double> comps;
    double leverage = 0.0;
    long nused = 0;
    for (const Point& p : points) {
      int n = 0;
      for (int i = p.begin; i < p.end; ++i) n += obs[i].used;
      if (n < 2) continue;
      for (int i = p.begin; i < p.end; ++i) {
        if (!obs[i].used) continue;
        comps.push_back(std::abs(obs[i].residual.x()));
        comps.push_back(std::abs(obs[i].residual.y()));
        leverage += 1.0 - 1.5 / n;
        ++nused;
      }
    }
    sigma_tri = comps.empty() ? 1.0 : 1.4826 * Median(comps) / std::sqrt(leverage / nused);
    if (!(sigma_tri > 1e-6)) sigma_tri = 1e-6;
    for (int pass = 0; pass < 2; ++pass) {
      const double bound = opt.outlier_sigma * sigma_tri;
      double ss = 0.0, dof = 0.0;
      for (const Point& p : points) {
        int n = 0;
        double s = 0.0;
        for (int i = p.begin; i < p.end; ++i) {
          if (obs[i].used && obs[i].residual.norm() <= bound) {
            ++n;
            s += obs[i].residual.squaredNorm();
          }
        }
        if (n < 2) continue;
        ss += s;
        dof += 2.0 * n - 3.0;
      }
      if (dof > 0.0) sigma_tri = std::max(1e-6, std::sqrt(ss / dof));
    }
  }
  // Inliers for the estimates: finite residual within the outlier bound of the (possibly
  // systematically inflated) triangulation noise.
  for (Obs& o : obs) {
    o.inlier = o.residual.allFinite() && o.residual.norm() <= opt.outlier_sigma * sigma_tri;
  }
  // The joint estimates run on a frame subsample of at most max_joint_points points.
  const long point_count = std::count_if(
      points.begin(), points.end(), [&](const Point& p) { return lm.valid(p.frame, p.landmark); });
  const int stride = std::max<long>(
      1, (point_count + opt.max_joint_points - 1) / std::max(1, opt.max_joint_points));
  auto joint_observation = [&](int i, int point) {
    internal::JointObservation jo;
    jo.camera = obs[i].camera;
    jo.point = point;
    jo.pixel = obs[i].pixel;
    jo.velocity = obs[i].velocity.allFinite() ? obs[i].velocity : Eigen::Vector2d::Zero();
    return jo;
  };
  // A camera off by a few pixels (e.g. rotated by a few tenths of a degree) pushes its own
  // residuals, and those of every camera it shares points with, beyond that bound, and the
  // triangulator may have outvoted it altogether — the camera would then escape every test
  // below. So the inlier test is made on a pre-corrected rig: a first joint estimate over every
  // observation of a frame subsample (Huber loss beyond 3 px, so gross outliers barely pull),
  // then each point re-triangulated from all its observations with that rig, and inliers those
  // within the outlier bound of the corrected residuals' robust noise. The tests themselves
  // still measure against the claimed rig.
  {
    internal::JointInput pre;
    pre.sigma_px = sigma_tri;
    pre.huber_px = 3.0;
    for (const Point& p : points) {
      if (p.frame % stride != 0 || !lm.valid(p.frame, p.landmark) || p.end - p.begin < 2) continue;
      const Eigen::Vector3d x = lm.position(p.frame, p.landmark);
      if (!x.allFinite()) continue;
      const int index = static_cast<int>(pre.points.size());
      pre.points.push_back(x);
      for (int i = p.begin; i < p.end; ++i) pre.observations.push_back(joint_observation(i, index));
    }
    const internal::JointEstimate pe = internal::EstimateCameraCorrections(rig, pre);
    // Only where some camera is off by a practical amount (its correction moves the image by
    // more than 1 px at the centre or corners); otherwise the claimed rig's test stands.
    bool off = false;
    for (int c = 0; pe.ok && c < nc; ++c) {
      const Camera& cam = rig.camera(c);
      const Eigen::Matrix<double, 6, 1>& k = pe.correction[c];
      const double shift =
          std::hypot(cam.fx() * k[1] + k[3], -cam.fy() * k[0] + k[4]);  // at the centre
      const double roll = 0.5 * std::hypot(cam.width(), cam.height()) * std::abs(k[2]);
      off = off || shift + roll > 1.0;
    }
    if (off) {
      Rig corrected = rig;
      for (int c = 0; c < nc; ++c) {
        corrected.set_camera(c, internal::CorrectedCamera(rig.camera(c), pe.correction[c]));
      }
      std::vector<Eigen::Vector2d> res(no, Eigen::Vector2d::Constant(kNaN));
      std::vector<double> lev(no, 0.0);
      // Per point: observations with the time term taken off the pixel, triangulated with the
      // corrected rig, the worst observation beyond the original bound dropped while ≥ 2 remain
      // (a gross outlier must not drag the point onto the others).
      const double drop_bound = opt.outlier_sigma * sigma_tri;
      ParallelFor(np, threads, kChunk, [&](long begin, long end) {
        std::vector<Obs> local;
        std::vector<const Obs*> ptrs;
        for (long pi = begin; pi < end; ++pi) {
          const Point& p = points[pi];
          if (!lm.valid(p.frame, p.landmark) || p.end - p.begin < 2) continue;
          Eigen::Vector3d x0 = lm.position(p.frame, p.landmark);
          if (!x0.allFinite()) continue;
          local.assign(obs.begin() + p.begin, obs.begin() + p.end);
          for (Obs& o : local) {
            if (o.velocity.allFinite()) o.pixel -= o.velocity * pe.correction[o.camera][5];
          }
          std::vector<char> active(local.size(), 1);
          std::vector<Eigen::Vector2d> r(local.size());
          Eigen::Vector3d x = x0;
          bool ok = false;
          for (;;) {
            ptrs.clear();
            for (std::size_t k = 0; k < local.size(); ++k) {
              if (active[k]) ptrs.push_back(&local[k]);
            }
            x = x0;
            Eigen::Matrix3d h;
            ok = Refine(corrected, ptrs.data(), static_cast<int>(ptrs.size()), &x, 3, &h);
            if (!ok) break;
            int worst = -1;
            double worst_norm = drop_bound;
            for (std::size_t k = 0; k < local.size(); ++k) {
              const auto px = corrected.camera(local[k].camera).Project(x);
              r[k] = px ? Eigen::Vector2d(local[k].pixel - *px) : Eigen::Vector2d::Constant(kNaN);
              if (active[k] && r[k].allFinite() && r[k].norm() > worst_norm) {
                worst_norm = r[k].norm();
                worst = static_cast<int>(k);
              }
            }
            if (worst < 0 || ptrs.size() <= 2) break;
            active[worst] = 0;
          }
          if (!ok) continue;
          const double lv = 1.0 - 1.5 / static_cast<double>(ptrs.size());
          for (std::size_t k = 0; k < local.size(); ++k) {
            res[p.begin + k] = r[k];
            lev[p.begin + k] = active[k] ? lv : 0.0;
          }
        }
      });
      std::vector<double> comps;
      double leverage = 0.0;
      long n = 0;
      for (long i = 0; i < no; ++i) {
        if (!res[i].allFinite() || !(lev[i] > 0.0)) continue;
        comps.push_back(std::abs(res[i].x()));
        comps.push_back(std::abs(res[i].y()));
        leverage += lev[i];
        ++n;
      }
      if (n > 0 && leverage > 0.0) {
        // The corrected residuals' robust noise, or the claimed rig's where that is lower (the
        // bound must not widen on clean data, where both estimate the same noise).
        const double sigma_pre =
            std::min(sigma_tri, std::max(1e-6, 1.4826 * Median(comps) / std::sqrt(leverage / n)));
        for (long i = 0; i < no; ++i) {
          obs[i].inlier = res[i].allFinite() && res[i].norm() <= opt.outlier_sigma * sigma_pre;
        }
      }
    }
  }

  // ---- held-out residuals: point from the other inlier cameras (≥ 2), projected (for every
  // observation, inlier or not: the outlier count needs them too).
  ParallelFor(np, threads, kChunk, [&](long begin, long end) {
    std::vector<const Obs*> others;
    for (long pi = begin; pi < end; ++pi) {
      const Point& p = points[pi];
      if (!lm.valid(p.frame, p.landmark)) continue;
      int n = 0;
      for (int i = p.begin; i < p.end; ++i) n += obs[i].inlier;
      if (n < 2) continue;
      const Eigen::Vector3d x0 = lm.position(p.frame, p.landmark);
      if (!x0.allFinite()) continue;
      for (int i = p.begin; i < p.end; ++i) {
        others.clear();
        for (int k = p.begin; k < p.end; ++k) {
          if (k != i && obs[k].inlier) others.push_back(&obs[k]);
        }
        if (others.size() < 2) continue;
        Eigen::Vector3d x = x0;
        Eigen::Matrix3d h;
        if (!Refine(rig, others.data(), static_cast<int>(others.size()), &x, 2, &h)) continue;
        Eigen::Matrix<double, 2, 3> j;
        const auto px = rig.camera(obs[i].camera).Project(x, &j);
        if (!px) continue;
        obs[i].held_out = obs[i].pixel - *px;
        const Eigen::Matrix2d cov = Eigen::Matrix2d::Identity() + j * h.ldlt().solve(j.transpose());
        const Eigen::LLT<Eigen::Matrix2d> llt(cov);
        if (llt.info() == Eigen::Success) {
          obs[i].held_out_white = llt.matrixL().solve(obs[i].held_out);
        }
      }
    }
  });

  // ---- joint estimate on a frame subsample.
  internal::JointInput joint_in;
  joint_in.sigma_px = sigma_tri;
  std::vector<int> joint_obs;  // index into obs per joint observation
  for (const Point& p : points) {
    if (p.frame % stride != 0 || !lm.valid(p.frame, p.landmark)) continue;
    int n = 0;
    for (int i = p.begin; i < p.end; ++i) n += obs[i].inlier;
    if (n < 2) continue;
    const int index = static_cast<int>(joint_in.points.size());
    joint_in.points.push_back(lm.position(p.frame, p.landmark));
    for (int i = p.begin; i < p.end; ++i) {
      if (!obs[i].inlier) continue;
      joint_in.observations.push_back(joint_observation(i, index));
      joint_obs.push_back(i);
    }
  }
  const internal::JointEstimate joint = internal::EstimateCameraCorrections(rig, joint_in);

  Diagnosis d;
  d.noise_px_estimated = joint.ok ? joint.sigma_px : sigma_tri;
  d.noise_px = opt.noise_px > 0.0 ? opt.noise_px : d.noise_px_estimated;
  const double sigma = d.noise_px;

  // ---- pair tests. A point seen by two cameras has no held-out residual, so without a test of
  // its own a trial whose points are mostly seen by two cameras would be judged on its few
  // points seen by more, a sample of particular poses rather than of the camera's detections.
  // The pair's residuals have one degree of freedom (the epipolar distance): their root sum
  // square s is |N(0, σ²)| under random error. s beyond outlier_sigma × max(σ, the robust spread
  // of s) is a gross error in one of the two cameras; the observations whose residual is beyond
  // the practical floor as well are flagged (the error splits between the two residuals, so each
  // shows at most the error itself).
  std::vector<std::array<int, 2>> pair_outlier_cameras;  // the two cameras of each outlier pair
  {
    std::vector<int> pair_points;
    std::vector<double> s_pair;
    for (int pi = 0; pi < np; ++pi) {
      const Point& p = points[pi];
      if (!lm.valid(p.frame, p.landmark)) continue;
      int n = 0, held = 0;
      double ss = 0.0;
      for (int i = p.begin; i < p.end; ++i) {
        if (obs[i].used && obs[i].residual.allFinite()) {
          ++n;
          ss += obs[i].residual.squaredNorm();
        }
        held += obs[i].held_out.allFinite();
      }
      if (n != 2 || held > 0) continue;
      pair_points.push_back(pi);
      s_pair.push_back(std::sqrt(ss));
    }
    if (s_pair.size() >= 10) {
      const double spread = std::max(sigma, 1.4826 * Median(s_pair));
      for (std::size_t k = 0; k < pair_points.size(); ++k) {
        const Point& p = points[pair_points[k]];
        std::array<int, 2> cams{};
        int n = 0;
        bool any = false;
        for (int i = p.begin; i < p.end; ++i) {
          if (!(obs[i].used && obs[i].residual.allFinite())) continue;
          obs[i].pair_tested = true;
          any |= s_pair[k] > opt.outlier_sigma * spread &&
                 obs[i].residual.norm() > opt.outlier_floor_px;
          cams[n++] = obs[i].camera;
        }
        // One gross error in the pair, of either observation: both are marked (each counts half
        // in the landmark and window fractions).
        if (any) {
          pair_outlier_cameras.push_back(cams);
          for (int i = p.begin; i < p.end; ++i) obs[i].pair_outlier = obs[i].pair_tested;
        }
      }
    }
  }

  const double p_outlier = std::exp(-0.5 * opt.outlier_sigma * opt.outlier_sigma);

  // ---- names: tags and distance pairs.
  const std::vector<std::string>& names = lm.marker_names();
  std::vector<TagName> tag_names(nl);
  for (int l = 0; l < nl; ++l) tag_names[l] = ParseTagName(names[l]);
  struct PairSpec {
    int a, b;
    double expected;
  };
  std::vector<PairSpec> pairs;
  {
    std::map<std::string, std::array<int, 5>> tags;  // tag → landmark of centre, corners 0..3
    std::map<std::string, std::vector<std::string>> segment_tags;
    for (int l = 0; l < nl; ++l) {
      const TagName& t = tag_names[l];
      if (!t.ok) continue;
      auto it = tags.find(t.tag);
      if (it == tags.end()) {
        it = tags.emplace(t.tag, std::array<int, 5>{-1, -1, -1, -1, -1}).first;
        segment_tags[t.segment].push_back(t.tag);
      }
      it->second[t.corner + 1] = l;
    }
    if (tag_size_m > 0.0) {
      for (const auto& [tag, idx] : tags) {
        const int* k = &idx[1];
        for (int s = 0; s < 4; ++s) {
          if (k[s] >= 0 && k[(s + 1) % 4] >= 0) pairs.push_back({k[s], k[(s + 1) % 4], tag_size_m});
        }
        for (int s = 0; s < 2; ++s) {
          if (k[s] >= 0 && k[s + 2] >= 0)
            pairs.push_back({k[s], k[s + 2], std::numbers::sqrt2 * tag_size_m});
        }
      }
    }
    for (const auto& [segment, list] : segment_tags) {
      for (std::size_t i = 0; i < list.size(); ++i) {
        for (std::size_t j = i + 1; j < list.size(); ++j) {
          const auto& a = tags[list[i]];
          const auto& b = tags[list[j]];
          const int la = a[0] >= 0 ? a[0] : a[1];
          const int lb = b[0] >= 0 ? b[0] : b[1];
          if (la >= 0 && lb >= 0) pairs.push_back({la, lb, kNaN});
        }
      }
    }
  }
  const int window =
      opt.window_frames > 0 ? opt.window_frames : std::max(10, static_cast<int>(std::lround(fps)));
  const int nw = std::max(1, (nf + window - 1) / window);

  // ---- the per-test level.
  d.tests = 5 * nc + 2 * nl + static_cast<int>(pairs.size()) + 2 + nw * (nc + 1);
  const double alpha = opt.false_alarm_rate / d.tests;
  d.threshold_alpha = alpha;
  const double z_alpha = NormalUpperQuantile(alpha);
  const double q1 = ChiSquareUpperQuantile(alpha, 1);
  const double q2 = ChiSquareUpperQuantile(alpha, 2);
  const double q3 = ChiSquareUpperQuantile(alpha, 3);
  auto outliers_significant = [&](double count, long n) {
    const double lambda = n * p_outlier;
    return n > 0 && count / n > opt.outlier_fraction_floor &&
           count > lambda + z_alpha * std::sqrt(lambda) + 1.0;
  };

  // ---- cameras.
  std::vector<double> delta(nc);
  for (int c = 0; c < nc; ++c) delta[c] = joint.correction[c][5];
  std::vector<int> by_delta(nc);
  for (int c = 0; c < nc; ++c) by_delta[c] = c;
  std::sort(by_delta.begin(), by_delta.end(), [&](int a, int b) { return delta[a] < delta[b]; });
  Eigen::VectorXd ref_weights = Eigen::VectorXd::Zero(nc);  // median camera(s)
  if (nc % 2 == 1) {
    ref_weights[by_delta[nc / 2]] = 1.0;
  } else {
    ref_weights[by_delta[nc / 2 - 1]] = 0.5;
    ref_weights[by_delta[nc / 2]] = 0.5;
  }
  double delta_ref = 0.0;
  for (int c = 0; c < nc; ++c) delta_ref += ref_weights[c] * delta[c];
  Eigen::MatrixXd delta_cov(nc, nc);
  for (int a = 0; a < nc; ++a) {
    for (int b = 0; b < nc; ++b) delta_cov(a, b) = joint.covariance(6 * a + 5, 6 * b + 5);
  }
  const int g = opt.grid_cells;
  std::vector<Eigen::Vector2d> camera_fit_a(nc, Eigen::Vector2d::Zero());
  std::vector<double> camera_fit_delta(nc, 0.0);
  std::vector<long> outlier_tests(nc, 0);  // observations tested by held-out or pair residuals
  for (int c = 0; c < nc; ++c) {
    const Camera& cam = rig.camera(c);
    CameraDiagnosis cd;
    cd.name = cam.name();
    // Held-out mean and velocity regression r = a + v δ.
    ClusterMean cm;
    double ss = 0.0;
    Eigen::Matrix3d ata = Eigen::Matrix3d::Zero();
    Eigen::Vector3d atb = Eigen::Vector3d::Zero();
    long total = 0, outliers = 0;
    for (const Obs& o : obs) {
      if (o.camera != c || !o.inlier || !o.held_out.allFinite()) continue;
      cm.Add(o.frame, o.held_out);
      ss += o.held_out.squaredNorm();
      if (o.velocity.allFinite()) {
        for (int k = 0; k < 2; ++k) {
          Eigen::Vector3d row(k == 0 ? 1.0 : 0.0, k == 1 ? 1.0 : 0.0, o.velocity[k]);
          ata += row * row.transpose();
          atb += row * o.held_out[k];
        }
      }
    }
    cd.observations = cm.n;
    cd.bias_px = cm.Mean();
    const Eigen::Matrix2d cov = cm.Covariance();
    cd.bias_se_px = cov.allFinite() ? Eigen::Vector2d(std::sqrt(cov(0, 0)), std::sqrt(cov(1, 1)))
                                    : Eigen::Vector2d::Constant(kNaN);
    cd.bias_chi2 = cm.Chi2();
    cd.held_out_rms_px = cm.n > 0 ? std::sqrt(ss / cm.n) : kNaN;
    if (std::abs(ata.determinant()) > 1e-12 * std::max(1.0, ata.norm())) {
      const Eigen::Matrix3d inv = ata.inverse();
      const Eigen::Vector3d beta = inv * atb;
      camera_fit_a[c] = beta.head<2>();
      camera_fit_delta[c] = beta[2];
      // Sandwich with frame clusters.
      Eigen::Matrix3d meat = Eigen::Matrix3d::Zero();
      Eigen::Vector3d score = Eigen::Vector3d::Zero();
      int last = -1;
      long clusters = 0;
      for (const Obs& o : obs) {
        if (o.camera != c || !o.inlier || !o.held_out.allFinite() || !o.velocity.allFinite())
          continue;
        if (o.frame != last) {
          meat += score * score.transpose();
          score.setZero();
          last = o.frame;
          ++clusters;
        }
        for (int k = 0; k < 2; ++k) {
          Eigen::Vector3d row(k == 0 ? 1.0 : 0.0, k == 1 ? 1.0 : 0.0, o.velocity[k]);
          score += row * (o.held_out[k] - row.dot(beta));
        }
      }
      meat += score * score.transpose();
      const Eigen::Matrix3d v = inv * meat * inv;
      cd.held_out_time_offset_ms = 1e3 * beta[2];
      cd.held_out_time_offset_se_ms = 1e3 * std::sqrt(std::max(0.0, v(2, 2)));
    }
    // Robust outliers: the held-out residual less the camera's fitted bias and time term,
    // beyond outlier_sigma × max(σ, the camera's robust spread) from its median.
    {
      // Detrended and whitened: e·|white|/|held_out| keeps the direction, scales by the
      // predictive spread of this observation's geometry.
      auto detrended = [&](const Obs& o) -> Eigen::Vector2d {
        const Eigen::Vector2d v = o.velocity.allFinite() ? o.velocity : Eigen::Vector2d::Zero();
        const Eigen::Vector2d e = o.held_out - camera_fit_a[c] - v * camera_fit_delta[c];
        const double n = o.held_out.norm();
        const double w = n > 0.0 ? o.held_out_white.norm() / n : 1.0;
        return e * w;
      };
      std::vector<double> eu, ev;
      for (const Obs& o : obs) {
        if (o.camera != c || !o.held_out_white.allFinite()) continue;
        const Eigen::Vector2d e = detrended(o);
        eu.push_back(e.x());
        ev.push_back(e.y());
      }
      if (eu.size() >= 10) {
        const Eigen::Vector2d med(Median(eu), Median(ev));
        std::vector<double> dev;
        for (std::size_t i = 0; i < eu.size(); ++i) {
          dev.push_back(std::abs(eu[i] - med.x()));
          dev.push_back(std::abs(ev[i] - med.y()));
        }
        const double spread = std::max(sigma, 1.4826 * Median(dev));
        for (Obs& o : obs) {
          if (o.camera != c || !o.held_out_white.allFinite()) continue;
          const Eigen::Vector2d v = o.velocity.allFinite() ? o.velocity : Eigen::Vector2d::Zero();
          o.outlier = (detrended(o) - med).norm() > opt.outlier_sigma * spread &&
                      (o.held_out - camera_fit_a[c] - v * camera_fit_delta[c]).norm() >
                          opt.outlier_floor_px;
          ++total;
          outliers += o.outlier;
        }
      }
    }
    for (const Obs& o : obs) total += o.camera == c && o.pair_tested;
    cd.outliers = outliers;
    outlier_tests[c] = total;

    // Joint estimate.
    const Eigen::Matrix<double, 6, 1>& x = joint.correction[c];
    const Eigen::Vector3d omega = x.head<3>();
    cd.rotation_deg = omega * kRadToDeg;
    cd.offset_px = x.segment<2>(3);
    Eigen::VectorXd w = -ref_weights;
    w[c] += 1.0;
    const double dt = delta[c] - delta_ref;
    const double dt_var = w.dot(delta_cov * w);
    cd.time_offset_ms = 1e3 * dt;
    cd.time_offset_se_ms = 1e3 * std::sqrt(std::max(0.0, dt_var));
    if (joint.ok) {
      const Eigen::Matrix3d cw = joint.covariance.block<3, 3>(6 * c, 6 * c);
      const Eigen::Matrix2d co = joint.covariance.block<2, 2>(6 * c + 3, 6 * c + 3);
      cd.pose_chi2 = omega.dot(cw.ldlt().solve(omega));
      cd.offset_chi2 = cd.offset_px.dot(co.ldlt().solve(cd.offset_px));
      cd.time_chi2 = dt_var > 0.0 ? dt * dt / dt_var : 0.0;
    }
    // Effects in pixels over the camera's joint observations; grid of fitted residuals. A
    // pan/tilt rotation and a 2-D offset move the image almost alike (they differ by the
    // rotation's second-order field only), so the split between them is weakly determined:
    // the verdict uses the well-determined total field (its mean: the equivalent image shift),
    // the roll (rotation about the optical axis, distinct from any shift) and the split only
    // where it is significant.
    const Camera rotated = internal::RotatedCamera(cam, omega);
    const Camera roll_only = internal::RotatedCamera(cam, Eigen::Vector3d(0.0, 0.0, omega.z()));
    std::array<Camera, 3> perturbed = {cam, cam, cam};
    constexpr double kStep = 1e-6;
    for (int k = 0; k < 3; ++k) {
      Eigen::Vector3d o = omega;
      o[k] += kStep;
      perturbed[k] = internal::RotatedCamera(cam, o);
    }
    Eigen::Matrix<double, 2, 6> lshift = Eigen::Matrix<double, 2, 6>::Zero();
    lshift.block<2, 2>(0, 3).setIdentity();
    Eigen::Vector2d shift_sum = Eigen::Vector2d::Zero();
    double pose_ss = 0.0, vel_ss = 0.0, roll_ss = 0.0;
    long nj = 0;
    const double width = cam.width() > 0 ? cam.width() : 0.0;
    const double height = cam.height() > 0 ? cam.height() : 0.0;
    double umax = width, vmax = height;
    if (width <= 0.0 || height <= 0.0) {
      for (const auto& jo : joint_in.observations) {
        if (jo.camera != c) continue;
        umax = std::max(umax, jo.pixel.x() + 1.0);
        vmax = std::max(vmax, jo.pixel.y() + 1.0);
      }
    }
    std::vector<Eigen::Vector2d> cell_sum(g * g, Eigen::Vector2d::Zero());
    std::vector<long> cell_n(g * g, 0);
    // Design effect of the camera's fitted residuals: the variance of their mean with frames as
    // clusters over the variance it would have if they were independent. A tag's 5 landmarks
    // (the centre from the corners) and a detector's errors on a slowly moving tag are
    // correlated within and across frames; the joint estimate's covariance assumes independent
    // noise, so its χ² tests are divided by this factor (≥ 1; ≈ 1 for independent noise).
    ClusterMean fitted;
    double fitted_ss = 0.0, claimed_ss = 0.0, corrected_ss = 0.0;
    long explained_n = 0;
    for (std::size_t k = 0; k < joint_in.observations.size(); ++k) {
      const auto& jo = joint_in.observations[k];
      if (jo.camera != c || !joint.ok) continue;
      if (joint.residual_px[k].allFinite()) {
        const Obs& o = obs[joint_obs[k]];
        fitted.Add(o.frame, joint.residual_px[k]);
        fitted_ss += joint.residual_px[k].squaredNorm();
        // Only observations the claimed triangulation used: a left-out one's table residual
        // is not a fitted residual and would count as explained.
        if (o.used && o.residual.allFinite()) {
          claimed_ss += o.residual.squaredNorm();
          corrected_ss += joint.residual_px[k].squaredNorm();
          ++explained_n;
        }
      }
      const Eigen::Vector3d& X = joint.points[jo.point];
      const auto p0 = cam.Project(X);
      const auto p1 = rotated.Project(X);
      const auto pr = roll_only.Project(X);
      if (!p0 || !p1 || !pr) continue;
      const Eigen::Vector2d field = *p1 - *p0 + cd.offset_px;
      shift_sum += field;
      pose_ss += field.squaredNorm();
      roll_ss += (*pr - *p0).squaredNorm();
      for (int a = 0; a < 3; ++a) {
        const auto pp = perturbed[a].Project(X);
        if (pp) lshift.col(a) += (*pp - *p1) / kStep;
      }
      vel_ss += jo.velocity.squaredNorm();
      ++nj;
      const Eigen::Vector2d& r = joint.residual_px[k];
      if (!r.allFinite() || umax <= 0.0 || vmax <= 0.0) continue;
      const int cu = std::clamp(static_cast<int>(jo.pixel.x() / umax * g), 0, g - 1);
      const int cv = std::clamp(static_cast<int>(jo.pixel.y() / vmax * g), 0, g - 1);
      cell_sum[cv * g + cu] += r;
      ++cell_n[cv * g + cu];
    }
    double design_effect = 1.0;
    if (fitted.n > 2 && fitted.clusters.size() > 10) {
      const double naive =
          (fitted_ss - static_cast<double>(fitted.n) * fitted.Mean().squaredNorm()) /
          (static_cast<double>(fitted.n) - 1.0) / static_cast<double>(fitted.n);  // both axes
      const Eigen::Matrix2d clustered = fitted.Covariance();
      if (naive > 0.0 && clustered.allFinite()) {
        design_effect = std::max(1.0, clustered.trace() / naive);
      }
    }
    cd.design_effect = design_effect;
    if (nj > 0) {
      cd.shift_px = shift_sum / static_cast<double>(nj);
      lshift.leftCols<3>() /= static_cast<double>(nj);
      const Eigen::Matrix<double, 6, 6> cc = joint.covariance.block<6, 6>(6 * c, 6 * c);
      const Eigen::Matrix2d vs = lshift * cc * lshift.transpose();
      cd.shift_chi2 = vs.determinant() > 0.0
                          ? cd.shift_px.dot(vs.ldlt().solve(cd.shift_px)) / design_effect
                          : 0.0;
      cd.roll_deg = omega.z() * kRadToDeg;
      cd.roll_chi2 = cc(2, 2) > 0.0 ? omega.z() * omega.z() / cc(2, 2) / design_effect : 0.0;
      cd.roll_effect_px = std::sqrt(roll_ss / nj);
      cd.equivalent_rotation_deg =
          std::atan(cd.shift_px.norm() / std::max(cam.fx(), cam.fy())) * kRadToDeg;
      const Eigen::Vector2d pan_tilt = omega.head<2>();
      cd.pan_tilt_chi2 = pan_tilt.dot(cc.block<2, 2>(0, 0).ldlt().solve(pan_tilt));
    }
    cd.pose_effect_px = nj > 0 ? std::sqrt(pose_ss / nj) : 0.0;
    cd.explained_px =
        explained_n > 0 ? std::sqrt(std::max(0.0, claimed_ss - corrected_ss) / explained_n) : 0.0;
    const double time_effect_px = nj > 0 ? std::sqrt(vel_ss / nj) * std::abs(dt) : 0.0;
    for (int k = 0; k < g * g; ++k) {
      if (cell_n[k] < 20) continue;
      const Eigen::Vector2d m = cell_sum[k] / static_cast<double>(cell_n[k]);
      cd.grid_chi2 += cell_n[k] * m.squaredNorm() / (sigma * sigma);
      cd.grid_dof += 2;
      cd.grid_max_px = std::max(cd.grid_max_px, m.norm());
    }
    cd.grid_dof = std::max(0, cd.grid_dof - 5);

    // Verdict: significant and above the floor; kind = largest image effect.
    struct Candidate {
      const char* kind;
      double effect_px;
      double magnitude;
      std::string reason;
    };
    std::vector<Candidate> found;
    // A correction that explains next to nothing of the camera's residuals is a direction the
    // data barely sees, not a fault, however significant (see DiagnoseOptions).
    const bool explains = cd.explained_px > opt.explained_floor_px;
    const bool shift_found =
        joint.ok && explains && cd.shift_chi2 > q2 && cd.shift_px.norm() > opt.bias_floor_px;
    const bool roll_found =
        joint.ok && explains && cd.roll_chi2 > q1 && cd.roll_effect_px > opt.pose_floor_px;
    if (roll_found) {
      found.push_back({"camera_pose", cd.roll_effect_px, std::abs(cd.roll_deg),
                       Fmt("rolled by %.3f° about the optical axis (%.2f px RMS, χ²₁ = %.0f)",
                           cd.roll_deg, cd.roll_effect_px, cd.roll_chi2)});
    }
    if (shift_found) {
      const bool rotation_needed = cd.pan_tilt_chi2 > q2 && cd.offset_chi2 <= q2;
      const bool offset_needed = cd.offset_chi2 > q2 && cd.pan_tilt_chi2 <= q2;
      std::string what = Fmt("image shifted by (%.2f, %.2f) px", cd.shift_px.x(), cd.shift_px.y()) +
                         Fmt(" (χ²₂ = %.0f), equivalent to a %.3f° pan/tilt", cd.shift_chi2,
                             cd.equivalent_rotation_deg);
      if (rotation_needed) {
        found.push_back({"camera_pose", cd.shift_px.norm(), cd.equivalent_rotation_deg,
                         what + "; the second-order field says rotation"});
      } else {
        cd.kind_ambiguous = !offset_needed;
        found.push_back({"camera_bias", cd.shift_px.norm(), cd.shift_px.norm(),
                         what + (offset_needed ? "; the second-order field says a 2-D offset"
                                               : "; a pan/tilt error of the calibration fits "
                                                 "as well (indistinguishable here)")});
      }
    }
    if (joint.ok && explains && cd.time_chi2 > q1 &&
        std::abs(cd.time_offset_ms) > opt.time_offset_floor_ms) {
      found.push_back({"time_offset", time_effect_px, cd.time_offset_ms,
                       Fmt("exposes %.2f ms after the median camera (± %.2f ms; image effect "
                           "%.2f px RMS)",
                           cd.time_offset_ms, cd.time_offset_se_ms, time_effect_px)});
    }
    if (cd.grid_dof > 0 && cd.grid_chi2 > ChiSquareUpperQuantile(alpha, cd.grid_dof) &&
        cd.grid_max_px > opt.distortion_floor_px) {
      found.push_back({"distortion", cd.grid_max_px, cd.grid_max_px,
                       Fmt("residual field varies over the image after corrections (largest "
                           "cell mean %.2f px, χ² = %.0f)",
                           cd.grid_max_px, cd.grid_chi2)});
    }
    if (!found.empty()) {
      std::stable_sort(found.begin(), found.end(), [](const Candidate& a, const Candidate& b) {
        return a.effect_px > b.effect_px;
      });
      cd.systematic = true;
      cd.kind = found.front().kind;
      cd.magnitude = found.front().magnitude;
      for (const Candidate& f : found) cd.reasons.push_back(std::string(f.kind) + ": " + f.reason);
    }
    if (cd.observations > 0) {
      cd.reasons.push_back(Fmt("held-out mean residual (%.3f, %.3f) px, χ²₂ = %.1f", cd.bias_px.x(),
                               cd.bias_px.y(), cd.bias_chi2));
    }
    d.cameras.push_back(std::move(cd));
  }
  // Camera outliers. A held-out outlier is the camera's own; a pair outlier is one of its two
  // cameras', shared in proportion to their outlier rates. The rates are estimated for
  // independent per-camera gross errors (P(pair outlier) ≈ p_a + p_b) by expectation–
  // maximisation from an even split, with a weak prior (kPriorTests pseudo-tests at the pooled
  // rate) so that a split the data cannot decide — pairs of only two cameras, whose likelihood
  // depends on p_a + p_b alone — stays near even instead of drifting to one camera. Where the
  // pairs of several cameras or held-out residuals tell them apart, a camera that errs alone
  // gets its pairs' outliers and its partners keep their own low rates.
  {
    constexpr double kPriorTests = 200.0;
    Eigen::MatrixXd pair_count = Eigen::MatrixXd::Zero(nc, nc);
    for (const auto& [a, b] : pair_outlier_cameras) {
      pair_count(a, b) += 1.0;
      pair_count(b, a) += 1.0;
    }
    double pooled_count = static_cast<double>(pair_outlier_cameras.size()), pooled_tests = 0.0;
    for (int c = 0; c < nc; ++c) {
      pooled_count += static_cast<double>(d.cameras[c].outliers);
      pooled_tests += static_cast<double>(outlier_tests[c]);
    }
    const double pooled = pooled_tests > 0.0 ? pooled_count / pooled_tests : 0.0;
    std::vector<double> count(nc, 0.0), rate(nc, 0.0);
    auto update_rates = [&]() {
      double change = 0.0;
      for (int c = 0; c < nc; ++c) {
        const double r = (count[c] + kPriorTests * pooled) / (outlier_tests[c] + kPriorTests);
        change = std::max(change, std::abs(r - rate[c]));
        rate[c] = r;
      }
      return change;
    };
    for (int c = 0; c < nc; ++c) {
      count[c] = static_cast<double>(d.cameras[c].outliers) + 0.5 * pair_count.row(c).sum();
    }
    update_rates();
    for (int it = 0; it < 10000; ++it) {
      for (int c = 0; c < nc; ++c) {
        count[c] = static_cast<double>(d.cameras[c].outliers);
        for (int b = 0; b < nc; ++b) {
          if (pair_count(c, b) == 0.0) continue;
          const double sum = rate[c] + rate[b];
          count[c] += pair_count(c, b) * (sum > 0.0 ? rate[c] / sum : 0.5);
        }
      }
      if (update_rates() <= 1e-12 * std::max(pooled, 1e-9)) break;
    }
    for (int c = 0; c < nc; ++c) {
      CameraDiagnosis& cd = d.cameras[c];
      long pair_outliers = 0;
      for (int b = 0; b < nc; ++b) pair_outliers += std::lround(pair_count(c, b));
      cd.pair_outliers = pair_outliers;
      cd.outlier_fraction = outlier_tests[c] > 0 ? count[c] / outlier_tests[c] : 0.0;
      if (!cd.systematic && outliers_significant(count[c], outlier_tests[c])) {
        cd.systematic = true;
        cd.kind = "outliers";
        cd.magnitude = cd.outlier_fraction;
        cd.reasons.insert(cd.reasons.begin(),
                          Fmt("outliers: %.1f %% of the observations beyond %.0f σ",
                              100.0 * cd.outlier_fraction, opt.outlier_sigma));
      }
    }
  }
  // The systematic camera with the largest effect explains landmark symptoms; with such a
  // camera, the other cameras' held-out residuals carry its error too, so their outlier counts
  // are not evidence of their own.
  std::string camera_cause;
  {
    bool any = false;
    for (const CameraDiagnosis& cd : d.cameras) any |= cd.systematic && cd.kind != "outliers";
    for (CameraDiagnosis& cd : d.cameras) {
      if (any && cd.systematic && cd.kind == "outliers") {
        cd.systematic = false;
        cd.kind.clear();
        cd.magnitude = 0.0;
        cd.reasons.front() += " (may be the effect of the systematic camera)";
      }
    }
    double best = -1.0;
    for (const CameraDiagnosis& cd : d.cameras) {
      if (cd.systematic && cd.kind != "outliers" && cd.magnitude > best) {
        best = cd.magnitude;
        camera_cause = cd.kind;
      }
    }
  }

  // ---- landmarks: whiteness, noise, outliers.
  {
    std::vector<double> num(nl, 0.0), den(nl, 0.0), ss(nl, 0.0), dof(nl, 0.0), pairs_n(nl, 0.0),
        used_components(nl, 0.0);
    std::vector<long> comps(nl, 0), total(nl, 0), outl_points(nl, 0);
    // Outliers per observation tested: a held-out outlier is one camera's; a pair outlier is a
    // gross error of one of its two observations, so each counts half (the point is one error
    // in two observations tested), which keeps the fraction a per-observation rate.
    std::vector<double> outl(nl, 0.0);
    // Residual components of a point with n cameras carry (2n − 3) / (2n) independent parts.
    std::vector<double> point_weight(np, 0.0);
    for (int pi = 0; pi < np; ++pi) {
      int n = 0;
      for (int i = points[pi].begin; i < points[pi].end; ++i) n += obs[i].used && obs[i].inlier;
      if (n >= 2) point_weight[pi] = (2.0 * n - 3.0) / (2.0 * n);
    }
    for (const Point& p : points) {
      int n = 0;
      for (int i = p.begin; i < p.end; ++i) n += obs[i].used && obs[i].inlier;
      bool point_outlier = false;
      for (int i = p.begin; i < p.end; ++i) {
        point_outlier |= obs[i].outlier || obs[i].pair_outlier;
        if (obs[i].held_out.allFinite() || obs[i].pair_tested) {
          ++total[p.landmark];
          outl[p.landmark] += obs[i].outlier ? 1.0 : obs[i].pair_outlier ? 0.5 : 0.0;
        }
        if (n >= 2 && obs[i].used && obs[i].inlier) {
          ss[p.landmark] += obs[i].residual.squaredNorm();
          dof[p.landmark] += (2.0 * n - 3.0) / n;
          used_components[p.landmark] += 2.0;
        }
      }
      outl_points[p.landmark] += point_outlier;
    }
    // Lag-1 autocorrelation per (landmark, camera) series, pooled per landmark.
    for (long k = 0; k < no;) {
      long e = k;
      while (e < no && same_track(track[e], track[k])) ++e;
      Eigen::Vector2d mean = Eigen::Vector2d::Zero();
      long n = 0;
      for (long i = k; i < e; ++i) {
        const Obs& o = obs[track[i]];
        if (o.inlier && o.used) {
          mean += o.residual;
          ++n;
        }
      }
      if (n >= 3) {
        mean /= static_cast<double>(n);
        const int l = obs[track[k]].landmark;
        for (long i = k; i < e; ++i) {
          const Obs& o = obs[track[i]];
          if (!(o.inlier && o.used)) continue;
          den[l] += (o.residual - mean).squaredNorm();
          comps[l] += 2;
          if (i + 1 < e) {
            const Obs& q = obs[track[i + 1]];
            if (q.frame == o.frame + 1 && q.inlier && q.used) {
              num[l] += (o.residual - mean).dot(q.residual - mean);
              pairs_n[l] += 2.0 * std::min(point_weight[o.point], point_weight[q.point]);
            }
          }
        }
      }
      k = e;
    }
    std::vector<LandmarkDiagnosis> out(nl);
    for (int l = 0; l < nl; ++l) {
      LandmarkDiagnosis& ld = out[l];
      ld.name = names[l];
      ld.samples = comps[l];
      if (dof[l] > 0.0) {
        ld.noise_sigma_px = std::sqrt(ss[l] / dof[l]);
        ld.chi2_ratio = ss[l] / dof[l] / (sigma * sigma);
        const double z = (ss[l] / (sigma * sigma) - dof[l]) / std::sqrt(2.0 * dof[l]);
        if (z > z_alpha && ld.chi2_ratio > 1.5) {
          ld.reasons.push_back(Fmt("noise %.2f× the detector noise (χ² ratio %.2f)",
                                   std::sqrt(ld.chi2_ratio), ld.chi2_ratio));
        }
      }
      ld.outlier_fraction = total[l] > 0 ? outl[l] / total[l] : 0.0;
      if (den[l] > 0.0 && pairs_n[l] > 0) {
        ld.lag1_autocorr = num[l] / den[l];
        const double z = ld.lag1_autocorr * std::sqrt(pairs_n[l]);
        // The correlated part of the residuals, as the image error it shows: a point seen by
        // n cameras keeps (2n − 3) of its 2n image error components in the residuals.
        const double correlated_px =
            std::isfinite(ld.noise_sigma_px)
                ? std::sqrt(std::max(ld.lag1_autocorr, 0.0) * used_components[l] / dof[l]) *
                      ld.noise_sigma_px
                : std::numeric_limits<double>::infinity();
        if (ld.lag1_autocorr > opt.autocorr_tolerance && z > z_alpha &&
            correlated_px > opt.landmark_floor_px) {
          ld.systematic = true;
          ld.kind = camera_cause.empty() ? "unexplained" : camera_cause;
          ld.reasons.push_back(
              Fmt("residuals not white: lag-1 autocorrelation %.2f > %.2f, correlated part %.2f px",
                  ld.lag1_autocorr, opt.autocorr_tolerance, correlated_px));
        }
      }
      // Outliers of one landmark: also in at least min_outlier_points frames, so that a single
      // awkward moment (a pose where two cameras' small calibration errors add up) is not a
      // pattern.
      if (outliers_significant(outl[l], total[l]) && outl_points[l] >= opt.min_outlier_points) {
        if (!ld.systematic) ld.kind = "outliers";
        ld.systematic = true;
        ld.reasons.push_back(
            Fmt("outliers: %.1f %% of the observations", 100.0 * ld.outlier_fraction));
      }
    }
    // σ in metres per coordinate: the landmark's pixel noise through each frame's geometry.
    ParallelFor(nl, threads, kChunk, [&](long begin, long end) {
      for (long l = begin; l < end; ++l) {
        const double s_px = std::isfinite(out[l].noise_sigma_px) && out[l].samples >= 20
                                ? out[l].noise_sigma_px
                                : sigma;
        double var = 0.0;
        long n = 0;
        std::vector<int> cams;
        for (int f = 0; f < nf; ++f) {
          if (!lm.valid(f, l)) continue;
          const std::uint64_t mask = lm.camera_mask(f, l);
          cams.clear();
          for (int c = 0; c < nc && c < 64; ++c) {
            if (mask & (std::uint64_t{1} << c)) cams.push_back(c);
          }
          if (cams.size() < 2) continue;
          const Eigen::Matrix3d cov = TriangulationCramerRao(rig, cams, lm.position(f, l), s_px);
          if (!cov.allFinite()) continue;
          var += cov.trace() / 3.0;
          ++n;
        }
        if (n > 0) out[l].noise_sigma_m = std::sqrt(var / n);
      }
    });
    d.landmarks = std::move(out);
  }

  // ---- distances.
  {
    double e_sum = 0.0;
    long e_n = 0;
    std::map<int, std::pair<double, long>> frame_e;  // frame → (Σ e, n)
    struct Sample {
      int frame;
      double e;
      Eigen::Vector3d mid;
    };
    std::vector<Sample> pooled;
    for (const PairSpec& ps : pairs) {
      DistanceDiagnosis dd;
      dd.pair = names[ps.a] + "-" + names[ps.b];
      dd.a = ps.a;
      dd.b = ps.b;
      dd.expected_m = ps.expected;
      std::vector<double> dist;
      std::vector<Eigen::Vector3d> mids;
      std::vector<int> frames;
      for (int f = 0; f < nf; ++f) {
        if (!lm.valid(f, ps.a) || !lm.valid(f, ps.b)) continue;
        const Eigen::Vector3d& pa = lm.position(f, ps.a);
        const Eigen::Vector3d& pb = lm.position(f, ps.b);
        dist.push_back((pa - pb).norm());
        mids.push_back(0.5 * (pa + pb));
        frames.push_back(f);
      }
      const long n = static_cast<long>(dist.size());
      dd.samples = n;
      if (n >= 5) {
        double mean = 0.0;
        Eigen::Vector3d mmid = Eigen::Vector3d::Zero();
        for (long i = 0; i < n; ++i) {
          mean += dist[i];
          mmid += mids[i];
        }
        mean /= n;
        mmid /= static_cast<double>(n);
        double var = 0.0;
        Eigen::Matrix3d mtm = Eigen::Matrix3d::Zero();
        Eigen::Vector3d mtd = Eigen::Vector3d::Zero();
        for (long i = 0; i < n; ++i) {
          var += (dist[i] - mean) * (dist[i] - mean);
          const Eigen::Vector3d m = mids[i] - mmid;
          mtm += m * m.transpose();
          mtd += m * (dist[i] - mean);
        }
        dd.mean_m = mean;
        dd.sd_m = std::sqrt(var / (n - 1));
        if (std::isfinite(ps.expected)) {
          dd.bias_m = mean - ps.expected;
          const double z = std::abs(dd.bias_m) / (dd.sd_m / std::sqrt(static_cast<double>(n)));
          if (z > z_alpha && std::abs(dd.bias_m) / ps.expected > opt.scale_floor &&
              std::abs(dd.bias_m) > opt.distance_floor_m) {
            dd.systematic = true;
            dd.kind = "scale";
            dd.reasons.push_back(
                Fmt("mean %.2f mm differs from the known %.2f mm", 1e3 * mean, 1e3 * ps.expected));
          }
          for (long i = 0; i < n; ++i) {
            const double e = (dist[i] - ps.expected) / ps.expected;
            pooled.push_back({frames[i], e, mids[i]});
            e_sum += e;
            ++e_n;
            auto& fe = frame_e[frames[i]];
            fe.first += e;
            ++fe.second;
          }
        }
        if (std::abs(mtm.determinant()) > 1e-18 && n > 10) {
          dd.slope = mtm.ldlt().solve(mtd);
          double rss = 0.0;
          for (long i = 0; i < n; ++i) {
            const double r = dist[i] - mean - dd.slope.dot(mids[i] - mmid);
            rss += r * r;
          }
          const double s2 = rss / (n - 4);
          const double chi2 = dd.slope.dot(mtm * dd.slope) / s2;
          const double effect = std::sqrt(dd.slope.dot(mtm * dd.slope) / n) / mean;
          if (!std::isfinite(ps.expected) && chi2 > q3 && effect > opt.position_scale_floor) {
            dd.systematic = true;
            dd.kind = "scale";
            dd.reasons.push_back(
                Fmt("rigid distance varies with the position in the volume "
                    "(±%.2f %% over ±1 sd, χ²₃ = %.0f)",
                    100.0 * effect, chi2));
          }
        }
      }
      d.distances.push_back(std::move(dd));
    }
    // Pooled relative bias with frame clusters; pooled position dependence (sandwich).
    if (frame_e.size() >= 2 && e_n > 0) {
      const double mean = e_sum / e_n;
      double v = 0.0;
      for (const auto& [f, se] : frame_e) {
        const double r = se.first - se.second * mean;
        v += r * r;
      }
      const double gcount = static_cast<double>(frame_e.size());
      v = v / (static_cast<double>(e_n) * e_n) * gcount / (gcount - 1.0);
      d.scale_bias = mean;
      d.scale_bias_se = std::sqrt(v);
      Eigen::Vector3d mmid = Eigen::Vector3d::Zero();
      for (const Sample& s : pooled) mmid += s.mid;
      mmid /= static_cast<double>(pooled.size());
      Eigen::Matrix3d mtm = Eigen::Matrix3d::Zero();
      Eigen::Vector3d mte = Eigen::Vector3d::Zero();
      for (const Sample& s : pooled) {
        mtm += (s.mid - mmid) * (s.mid - mmid).transpose();
        mte += (s.mid - mmid) * (s.e - mean);
      }
      bool slope_systematic = false;
      double effect = 0.0, chi2 = 0.0;
      if (std::abs(mtm.determinant()) > 1e-18) {
        const Eigen::Matrix3d inv = mtm.inverse();
        d.scale_slope = inv * mte;
        Eigen::Matrix3d meat = Eigen::Matrix3d::Zero();
        Eigen::Vector3d score = Eigen::Vector3d::Zero();
        std::vector<std::size_t> order(pooled.size());
        for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
        std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
          return pooled[a].frame < pooled[b].frame;
        });
        int last = -1;
        for (std::size_t i : order) {
          const Sample& s = pooled[i];
          if (s.frame != last) {
            meat += score * score.transpose();
            score.setZero();
            last = s.frame;
          }
          score += (s.mid - mmid) * (s.e - mean - d.scale_slope.dot(s.mid - mmid));
        }
        meat += score * score.transpose();
        const Eigen::Matrix3d vs = inv * meat * inv;
        chi2 = d.scale_slope.dot(vs.ldlt().solve(d.scale_slope));
        effect = std::sqrt(d.scale_slope.dot(mtm * d.scale_slope) / pooled.size());
        slope_systematic = chi2 > q3 && effect > opt.position_scale_floor;
      }
      const double z = std::abs(mean) / d.scale_bias_se;
      if (z > z_alpha && std::abs(mean) > opt.scale_floor) {
        d.kinds.push_back("scale");
        d.findings.push_back(Fmt("scale: known distances are %+.2f %% off (± %.2f %%)",
                                 100.0 * mean, 100.0 * d.scale_bias_se));
      }
      if (slope_systematic) {
        if (std::find(d.kinds.begin(), d.kinds.end(), "scale") == d.kinds.end())
          d.kinds.push_back("scale");
        d.findings.push_back(
            Fmt("scale: known distances vary with the position in the volume "
                "(±%.2f %% over ±1 sd, χ²₃ = %.0f)",
                100.0 * effect, chi2));
      }
    }
  }

  // ---- windows: transient shifts of the held-out residual (after each camera's velocity
  // regression) and bursts of outliers.
  {
    std::vector<std::vector<ClusterMean>> shift(nw, std::vector<ClusterMean>(nc));
    std::vector<long> w_total(nw, 0);
    std::vector<double> w_out(nw, 0.0);  // a pair outlier counts half, as for the landmarks
    for (const Obs& o : obs) {
      const int w = std::min(nw - 1, o.frame / window);
      if (o.pair_tested) {
        ++w_total[w];
        w_out[w] += o.pair_outlier ? 0.5 : 0.0;
      }
      if (!o.held_out.allFinite()) continue;
      ++w_total[w];
      w_out[w] += o.outlier;
      if (!o.inlier) continue;
      const Eigen::Vector2d v = o.velocity.allFinite() ? o.velocity : Eigen::Vector2d::Zero();
      shift[w][o.camera].Add(o.frame,
                             o.held_out - camera_fit_a[o.camera] - v * camera_fit_delta[o.camera]);
    }
    for (int w = 0; w < nw; ++w) {
      WindowDiagnosis wd;
      wd.first_frame = w * window;
      wd.last_frame = std::min(nf, (w + 1) * window) - 1;
      wd.start_s = wd.first_frame / fps;
      wd.end_s = (wd.last_frame + 1) / fps;
      double best = 0.0;
      for (int c = 0; c < nc; ++c) {
        const ClusterMean& cm = shift[w][c];
        if (cm.n < 20 || cm.clusters.size() < 5) continue;
        const double m = cm.Mean().norm();
        if (cm.Chi2() > q2 && m > opt.transient_floor_px && m > best) {
          best = m;
          wd.systematic = true;
          wd.kind = "camera_bias";
          wd.camera = rig.camera(c).name();
          wd.magnitude = m;
        }
      }
      if (wd.systematic && !camera_cause.empty()) {
        // A known faulty camera moves every camera's held-out residual with the subject's
        // position: not evidence of a separate transient.
        wd.systematic = false;
        wd.kind.clear();
        wd.reasons.push_back(wd.camera + Fmt(" shifted by %.2f px in this window (may be the "
                                             "effect of the systematic camera)",
                                             best));
      } else if (wd.systematic) {
        wd.reasons.push_back(Fmt("camera shifted by %.2f px in this window", best));
      } else if (outliers_significant(w_out[w], w_total[w])) {
        wd.systematic = true;
        wd.kind = "outliers";
        wd.magnitude = w_out[w] / w_total[w];
        wd.reasons.push_back(Fmt("outliers: %.1f %% of the observations", 100.0 * wd.magnitude));
      }
      d.windows.push_back(std::move(wd));
    }
  }

  // ---- overall.
  auto add_kind = [&](const std::string& k) {
    if (std::find(d.kinds.begin(), d.kinds.end(), k) == d.kinds.end()) d.kinds.push_back(k);
  };
  for (const CameraDiagnosis& cd : d.cameras) {
    if (!cd.systematic) continue;
    add_kind(cd.kind);
    d.findings.push_back(cd.name + ": " + cd.reasons.front());
  }
  long sys_landmarks = 0, sys_distances = 0, sys_windows = 0;
  for (const LandmarkDiagnosis& ld : d.landmarks) {
    if (!ld.systematic) continue;
    ++sys_landmarks;
    if (ld.kind != "unexplained" || camera_cause.empty()) add_kind(ld.kind);
  }
  for (const DistanceDiagnosis& dd : d.distances) {
    if (dd.systematic) {
      ++sys_distances;
      add_kind(dd.kind);
    }
  }
  for (const WindowDiagnosis& wd : d.windows) {
    if (wd.systematic) {
      ++sys_windows;
      add_kind(wd.kind);
    }
  }
  if (sys_landmarks > 0)
    d.findings.push_back(std::to_string(sys_landmarks) + " landmark(s) with systematic residuals");
  if (sys_distances > 0)
    d.findings.push_back(std::to_string(sys_distances) +
                         " rigid distance(s) off or position dependent");
  if (sys_windows > 0)
    d.findings.push_back(std::to_string(sys_windows) + " time window(s) with transient errors");
  d.systematic = !d.kinds.empty();
  if (!d.systematic) {
    d.findings.push_back(
        Fmt("random: residuals consistent with detector noise σ = %.3f px", sigma));
  }
  d.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  return d;
}

}  // namespace kt::reconstruct
