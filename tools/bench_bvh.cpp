// Benchmark of the spatial index (core/geometry/bvh): build time, closest-point
// and winding-number throughput on generated tori. Single thread.
//
//   bench_bvh [--quick] [major_segments minor_segments]   (default 1000 500 ->
//   1M triangles; --quick: only the build and the near-surface closest rows)
//
// Prints one table row per measurement: what, count, milliseconds, queries per
// second.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "core/geometry/bvh.h"
#include "tests/unit/common/shapes.h"  // the same generated torus as the BVH tests

namespace {

using hex::Surface;
using hex::geometry::Bvh;
using hex::geometry::Vec3;

constexpr double kPi = 3.14159265358979323846;
constexpr double kMajor = 1.0;
constexpr double kMinor = 0.35;


/** Points on random triangles moved along the normal by up to +-offset. */
std::vector<Vec3> NearSurfacePoints(const Surface& s, std::size_t n,
                                    double offset, std::mt19937_64& rng) {
  std::uniform_int_distribution<std::size_t> tri(0, s.TriangleCount() - 1);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::vector<Vec3> pts(n);
  for (Vec3& q : pts) {
    const std::size_t t = tri(rng);
    double b1 = unit(rng), b2 = unit(rng);
    if (b1 + b2 > 1) b1 = 1 - b1, b2 = 1 - b2;
    const double* p0 = &s.positions[3 * s.triangles[3 * t]];
    const double* p1 = &s.positions[3 * s.triangles[3 * t + 1]];
    const double* p2 = &s.positions[3 * s.triangles[3 * t + 2]];
    Vec3 e1{}, e2{}, nn{};
    for (int k = 0; k < 3; ++k) e1[k] = p1[k] - p0[k], e2[k] = p2[k] - p0[k];
    nn = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2],
          e1[0] * e2[1] - e1[1] * e2[0]};
    const double len = std::sqrt(nn[0] * nn[0] + nn[1] * nn[1] + nn[2] * nn[2]);
    const double h = offset * (2 * unit(rng) - 1) / len;
    for (int k = 0; k < 3; ++k)
      q[k] = p0[k] + b1 * e1[k] + b2 * e2[k] + h * nn[k];
  }
  return pts;
}

/** Spreads the low 21 bits of v to every third bit (Morton code helper). */
uint64_t Spread3(uint64_t v) {
  v &= 0x1fffff;
  v = (v | v << 32) & 0x1f00000000ffffull;
  v = (v | v << 16) & 0x1f0000ff0000ffull;
  v = (v | v << 8) & 0x100f00f00f00f00full;
  v = (v | v << 4) & 0x10c30c30c30c30c3ull;
  v = (v | v << 2) & 0x1249249249249249ull;
  return v;
}

/** The same points in Morton (Z-curve) order: spatially coherent, as a grid
 * sweep issues its queries. */
std::vector<Vec3> MortonSorted(std::vector<Vec3> pts) {
  const double ext = kMajor + kMinor + 0.1;
  auto code = [&](const Vec3& q) {
    uint64_t c = 0;
    for (int k = 0; k < 3; ++k) {
      const double u = std::min(std::max((q[k] + ext) / (2 * ext), 0.0), 1.0);
      c |= Spread3(static_cast<uint64_t>(u * 2097151.0)) << k;
    }
    return c;
  };
  std::vector<std::pair<uint64_t, std::size_t>> keys(pts.size());
  for (std::size_t i = 0; i < pts.size(); ++i) keys[i] = {code(pts[i]), i};
  std::sort(keys.begin(), keys.end());
  std::vector<Vec3> out(pts.size());
  for (std::size_t i = 0; i < pts.size(); ++i) out[i] = pts[keys[i].second];
  return out;
}

/** Uniform points in the torus bounding box. */
std::vector<Vec3> BoxPoints(std::size_t n, std::mt19937_64& rng) {
  const double ext = kMajor + kMinor;
  std::uniform_real_distribution<double> xy(-ext, ext), z(-kMinor, kMinor);
  std::vector<Vec3> pts(n);
  for (Vec3& q : pts) q = {xy(rng), xy(rng), z(rng)};
  return pts;
}

/** Wall clock and process CPU time together: the machine is shared, so the CPU
 * time is the figure to compare (wall time includes waiting for other
 * processes). */
struct Timer {
  std::chrono::steady_clock::time_point wall = std::chrono::steady_clock::now();
  std::clock_t cpu = std::clock();
  double WallMs() const {
    return std::chrono::duration<double, std::milli>(
               std::chrono::steady_clock::now() - wall)
        .count();
  }
  double CpuMs() const {
    return 1000.0 * double(std::clock() - cpu) / CLOCKS_PER_SEC;
  }
};

void Row(const char* what, std::size_t n, const Timer& t) {
  const double cpu = t.CpuMs(), wall = t.WallMs();
  std::printf("| %-44s | %9zu | %9.1f | %9.1f | %12.0f |\n", what, n, cpu, wall,
              n / (cpu * 1e-3));
}

template <class F>
void TimeQueries(const char* what, const std::vector<Vec3>& pts, F&& f) {
  double checksum = 0;
  const Timer t;
  for (const Vec3& q : pts) checksum += f(q);
  Row(what, pts.size(), t);
  std::fprintf(stderr, "  (checksum %.6g)\n", checksum);
}

void BenchSurface(const char* name, const Surface& s, std::size_t nq,
                  bool quick) {
  std::printf("\n%s: %zu triangles, %zu vertices\n", name, s.TriangleCount(),
              s.VertexCount());
  std::printf("| %-44s | %9s | %9s | %9s | %12s |\n", "measurement", "count",
              "cpu ms", "wall ms", "per cpu second");
  const std::string dash11(11, '-');
  std::printf("|%s|%s|%s|%s|%s|\n", std::string(46, '-').c_str(),
              dash11.c_str(), dash11.c_str(), dash11.c_str(),
              std::string(14, '-').c_str());
  const Timer t_build;
  const Bvh bvh(s);
  Row("build (triangles/s)", s.TriangleCount(), t_build);
  std::mt19937_64 rng(12345);
  const double diag =
      2 * std::sqrt(2 * std::pow(kMajor + kMinor, 2) + kMinor * kMinor);
  const std::vector<Vec3> near = NearSurfacePoints(s, nq, 0.01 * diag, rng);
  const std::vector<Vec3> close = NearSurfacePoints(s, nq, 0.001 * diag, rng);
  const std::vector<Vec3> box = BoxPoints(nq, rng);
  const std::vector<Vec3> near_z = MortonSorted(near),
                          box_z = MortonSorted(box);
  auto closest = [&](const Vec3& q) { return bvh.Closest(q).distance2; };
  auto winding = [&](const Vec3& q) { return bvh.WindingNumber(q); };
  TimeQueries("Closest, |offset| <= 0.1% diag, random order", close, closest);
  // Same points, spatially coherent order (as a grid sweep issues them). The
  // issue-3 target (2M/s) names no order: this row, the random-order row above
  // and the batch rows below (which sort the points themselves) are all
  // reported.
  const std::vector<Vec3> close_z = MortonSorted(close);
  TimeQueries("Closest, |offset| <= 0.1% diag, Morton order", close_z, closest);
  // The batch query (orders the points along a Morton curve itself).
  {
    std::vector<hex::geometry::ClosestHit> hits(close.size());
    const Timer t;
    bvh.ClosestMany(close.data(), close.size(), hits.data());
    Row("ClosestMany, |offset| <= 0.1% diag, random", close.size(), t);
    const Timer t2;
    bvh.ClosestMany(close_z.data(), close_z.size(), hits.data());
    Row("ClosestMany, |offset| <= 0.1% diag, Morton", close_z.size(), t2);
  }
  // The cursor for coherent sweeps (same answers, seeded by the last one).
  hex::geometry::ClosestQuery cursor(bvh);
  auto seeded = [&](const Vec3& q) { return cursor.Closest(q).distance2; };
  TimeQueries("ClosestQuery, |offset| <= 0.1% diag, Morton", close_z, seeded);
  cursor.Reset();
  TimeQueries("ClosestQuery, |offset| <= 0.1% diag, random", close, seeded);
  if (quick) return;
  TimeQueries("Closest, |offset| <= 1% diag, random order", near, closest);
  TimeQueries("Closest, |offset| <= 1% diag, Morton order", near_z, closest);
  cursor.Reset();
  TimeQueries("ClosestQuery, |offset| <= 1% diag, Morton", near_z, seeded);
  TimeQueries("Closest, uniform in bbox, random order", box, closest);
  TimeQueries("Closest, uniform in bbox, Morton order", box_z, closest);
  cursor.Reset();
  TimeQueries("ClosestQuery, uniform in bbox, Morton", box_z, seeded);
  TimeQueries("WindingNumber, |offset| <= 1% diag, random", near, winding);
  TimeQueries("WindingNumber, |offset| <= 1% diag, Morton", near_z, winding);
  TimeQueries("WindingNumber, uniform in bbox, random", box, winding);
  TimeQueries("WindingNumber, uniform in bbox, Morton", box_z, winding);
  TimeQueries("Inside, uniform in bbox, Morton", box_z,
              [&](const Vec3& q) { return bvh.Inside(q) ? 1.0 : 0.0; });
  TimeQueries("FirstHit, uniform in bbox, random", box, [&](const Vec3& q) {
    return bvh.FirstHit(q, {1, 0.1234, 0.0567}).t;
  });
}

}  // namespace

int main(int argc, char** argv) {
  int nu = 1000, nv = 500;
  const bool quick = argc > 1 && std::string(argv[1]) == "--quick";
  if (quick) --argc, ++argv;
  if (argc == 3) {
    nu = std::atoi(argv[1]);
    nv = std::atoi(argv[2]);
  }
  if (nu < 3 || nv < 3) {
    std::fprintf(stderr,
                 "usage: bench_bvh [--quick] [major_segments>=3 "
                 "minor_segments>=3]\n");
    return 2;
  }
  BenchSurface("torus (large)", hex::testing::Torus(nu, nv, kMajor, kMinor), 1000000, quick);
  BenchSurface("torus (20k, core-mesh inside test)", hex::testing::Torus(100, 100, kMajor, kMinor),
               1000000, quick);
  return 0;
}
