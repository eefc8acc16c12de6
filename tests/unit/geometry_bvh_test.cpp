// Tests of the spatial index (core/geometry/bvh.h): every query against a
// brute-force loop over all triangles, on generated shapes (icosphere,
// 12-triangle cube, torus) and on the public corpus models.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <random>
#include <string>
#include <vector>

#include "common/required_tool.h"
#include "common/shapes.h"
#include "core/geometry/bvh.h"
#include "core/geometry/bvh_internal.h"

namespace hex::geometry {
namespace {

using internal::Cross;
using internal::Dot;
using internal::Norm;
using internal::Norm2;
using internal::Sub;

constexpr double kPi = 3.14159265358979323846;

// ---------------------------------------------------------------- shapes

Vec3 Vertex(const Surface& s, uint32_t v) {
  return {s.positions[3 * v], s.positions[3 * v + 1], s.positions[3 * v + 2]};
}

Vec3 Corner(const Surface& s, std::size_t t, int k) {
  return Vertex(s, s.triangles[3 * t + k]);
}

uint32_t AddVertex(Surface& s, const Vec3& p) {
  s.positions.insert(s.positions.end(), p.begin(), p.end());
  return static_cast<uint32_t>(s.VertexCount() - 1);
}

/** Unit-radius icosphere (outward), 20 * 4^levels triangles, centred at c,
 * radius r. */
Surface Icosphere(int levels, const Vec3& c = {0, 0, 0}, double r = 1.0) {
  const double g = (1 + std::sqrt(5.0)) / 2;
  std::vector<Vec3> v = {{-1, g, 0}, {1, g, 0}, {-1, -g, 0}, {1, -g, 0},
                         {0, -1, g}, {0, 1, g}, {0, -1, -g}, {0, 1, -g},
                         {g, 0, -1}, {g, 0, 1}, {-g, 0, -1}, {-g, 0, 1}};
  std::vector<uint32_t> f = {
      0, 11, 5,  0, 5,  1, 0, 1, 7, 0, 7,  10, 0, 10, 11, 1, 5, 9, 5, 11,
      4, 11, 10, 2, 10, 7, 6, 7, 1, 8, 3,  9,  4, 3,  4,  2, 3, 2, 6, 3,
      6, 8,  3,  8, 9,  4, 9, 5, 2, 4, 11, 6,  2, 10, 8,  6, 7, 9, 8, 1};
  for (int l = 0; l < levels; ++l) {
    std::map<std::pair<uint32_t, uint32_t>, uint32_t> mid;
    auto midpoint = [&](uint32_t a, uint32_t b) {
      const auto key = std::make_pair(std::min(a, b), std::max(a, b));
      auto it = mid.find(key);
      if (it != mid.end()) return it->second;
      v.push_back(internal::Scale(internal::Add(v[a], v[b]), 0.5));
      return mid[key] = static_cast<uint32_t>(v.size() - 1);
    };
    std::vector<uint32_t> nf;
    for (std::size_t t = 0; t < f.size(); t += 3) {
      const uint32_t a = f[t], b = f[t + 1], cc = f[t + 2];
      const uint32_t ab = midpoint(a, b), bc = midpoint(b, cc),
                     ca = midpoint(cc, a);
      nf.insert(nf.end(), {a, ab, ca, b, bc, ab, cc, ca, bc, ab, bc, ca});
    }
    f.swap(nf);
  }
  Surface s;
  for (const Vec3& p : v)
    AddVertex(s, internal::Add(c, internal::Scale(p, r / Norm(p))));
  s.triangles = f;
  return s;
}

/** Unit cube [0,1]^3 as 12 outward triangles. */
Surface Cube12() {
  Surface s;
  for (int i = 0; i < 8; ++i)
    AddVertex(s, {double(i & 1), double((i >> 1) & 1), double(i >> 2)});
  s.triangles = {0, 2, 3, 0, 3, 1,   // z = 0 (normal -z)
                 4, 5, 7, 4, 7, 6,   // z = 1
                 0, 1, 5, 0, 5, 4,   // y = 0
                 2, 6, 7, 2, 7, 3,   // y = 1
                 0, 4, 6, 0, 6, 2,   // x = 0
                 1, 3, 7, 1, 7, 5};  // x = 1
  return s;
}

using testing::Torus;

/** Union of two surfaces (second's vertex ids shifted). */
Surface Merge(const Surface& a, const Surface& b) {
  Surface s = a;
  const uint32_t off = static_cast<uint32_t>(a.VertexCount());
  s.positions.insert(s.positions.end(), b.positions.begin(), b.positions.end());
  for (uint32_t v : b.triangles) s.triangles.push_back(v + off);
  return s;
}

/** Removes the listed triangles. */
Surface WithoutTriangles(const Surface& in, std::vector<std::size_t> drop) {
  Surface s;
  s.positions = in.positions;
  std::sort(drop.begin(), drop.end());
  for (std::size_t t = 0; t < in.TriangleCount(); ++t) {
    if (std::binary_search(drop.begin(), drop.end(), t)) continue;
    s.triangles.insert(s.triangles.end(), &in.triangles[3 * t],
                       &in.triangles[3 * t + 3]);
  }
  return s;
}

/** Minimal binary STL reader with exact vertex welding (the real reader lives
 * in io/). */
bool LoadBinaryStl(const std::string& path, Surface& s) {
  std::ifstream in(path, std::ios::binary);
  std::vector<char> bytes((std::istreambuf_iterator<char>(in)), {});
  if (bytes.size() < 84) return false;
  uint32_t n;
  std::memcpy(&n, &bytes[80], 4);
  if (bytes.size() != 84 + 50ull * n) return false;
  std::map<std::array<float, 3>, uint32_t> weld;
  for (uint32_t t = 0; t < n; ++t) {
    for (int k = 0; k < 3; ++k) {
      std::array<float, 3> p;
      std::memcpy(p.data(), &bytes[84 + 50ull * t + 12 + 12 * k], 12);
      auto [it, added] = weld.emplace(p, uint32_t(weld.size()));
      if (added) AddVertex(s, {p[0], p[1], p[2]});
      s.triangles.push_back(it->second);
    }
  }
  return true;
}

std::vector<std::string> CorpusModels() {
  std::vector<std::string> paths;
  const std::filesystem::path dir =
      std::filesystem::path(HEXMESH_SHARED_DIR) / "corpus/public";
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator(dir, ec)) {
    if (e.path().extension() == ".stl") paths.push_back(e.path().string());
  }
  std::sort(paths.begin(), paths.end());
  return paths;
}

// ---------------------------------------------------------------- brute force

double Diagonal(const Surface& s) {
  Vec3 lo{1e300, 1e300, 1e300}, hi{-1e300, -1e300, -1e300};
  for (std::size_t v = 0; v < s.VertexCount(); ++v) {
    for (int k = 0; k < 3; ++k) {
      lo[k] = std::min(lo[k], s.positions[3 * v + k]);
      hi[k] = std::max(hi[k], s.positions[3 * v + k]);
    }
  }
  return Norm(Sub(hi, lo));
}

ClosestHit BruteClosest(const Surface& s, const Vec3& p) {
  ClosestHit best;
  for (std::size_t t = 0; t < s.TriangleCount(); ++t) {
    const auto tp = internal::ClosestPointOnTriangle(
        p, Corner(s, t, 0), Corner(s, t, 1), Corner(s, t, 2));
    const double d2 = Norm2(Sub(p, tp.point));
    if (d2 < best.distance2) best = {int32_t(t), tp.point, tp.bary, d2};
  }
  return best;
}

/** Independent closest-point: plane projection if inside, else the nearest
 * edge. */
double IndependentDistance2(const Vec3& p, const Vec3& a, const Vec3& b,
                            const Vec3& c) {
  const Vec3 n = Cross(Sub(b, a), Sub(c, a));
  const double h = Dot(Sub(p, a), n) / Norm2(n);
  const Vec3 q = Sub(p, internal::Scale(n, h));
  const double wa = Dot(Cross(Sub(b, q), Sub(c, q)), n);
  const double wb = Dot(Cross(Sub(c, q), Sub(a, q)), n);
  const double wc = Dot(Cross(Sub(a, q), Sub(b, q)), n);
  if (wa >= 0 && wb >= 0 && wc >= 0) return Norm2(Sub(p, q));
  double best = 1e300;
  const Vec3 v[3] = {a, b, c};
  for (int k = 0; k < 3; ++k) {
    const Vec3 e = Sub(v[(k + 1) % 3], v[k]);
    const double t = std::clamp(Dot(Sub(p, v[k]), e) / Norm2(e), 0.0, 1.0);
    best = std::min(best,
                    Norm2(Sub(p, internal::Add(v[k], internal::Scale(e, t)))));
  }
  return best;
}

RayHit BruteFirstHit(const Surface& s, const Vec3& o, const Vec3& d,
                     double t_min, double t_max) {
  RayHit best;
  const auto shear = internal::MakeRayShear(o, d);
  const double lo = std::nextafter(t_min, 1e300);
  for (std::size_t t = 0; t < s.TriangleCount(); ++t) {
    RayHit h;
    if (internal::RayTriangle(shear, Corner(s, t, 0), Corner(s, t, 1),
                              Corner(s, t, 2), lo, t_max, h.t, h.bary) &&
        h.t < best.t) {
      best = {int32_t(t), h.t, h.bary};
    }
  }
  return best;
}

std::vector<std::pair<double, int32_t>> BruteSegment(const Surface& s,
                                                     const Vec3& a,
                                                     const Vec3& b) {
  std::vector<std::pair<double, int32_t>> hits;
  const auto shear = internal::MakeRayShear(a, Sub(b, a));
  for (std::size_t t = 0; t < s.TriangleCount(); ++t) {
    double tt;
    Vec3 bary;
    if (internal::RayTriangle(shear, Corner(s, t, 0), Corner(s, t, 1),
                              Corner(s, t, 2), 0.0, 1.0, tt, bary)) {
      hits.push_back({tt, int32_t(t)});
    }
  }
  std::sort(hits.begin(), hits.end());
  return hits;
}

/** Generic 13-axis separating-axis test in absolute coordinates (independent
 * code). */
bool BruteSat(const Vec3 tri[3], const Box3& box) {
  const Vec3 c = internal::Scale(internal::Add(box.min, box.max), 0.5);
  const Vec3 h = internal::Scale(Sub(box.max, box.min), 0.5);
  std::vector<Vec3> axes = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  const Vec3 e[3] = {Sub(tri[1], tri[0]), Sub(tri[2], tri[1]),
                     Sub(tri[0], tri[2])};
  axes.push_back(Cross(e[0], e[1]));
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) axes.push_back(Cross(axes[i], e[j]));
  }
  for (const Vec3& ax : axes) {
    double tmin = 1e300, tmax = -1e300;
    for (int k = 0; k < 3; ++k) {
      tmin = std::min(tmin, Dot(ax, tri[k]));
      tmax = std::max(tmax, Dot(ax, tri[k]));
    }
    const double r = h[0] * std::fabs(ax[0]) + h[1] * std::fabs(ax[1]) +
                     h[2] * std::fabs(ax[2]);
    if (tmin > Dot(ax, c) + r || tmax < Dot(ax, c) - r) return false;
  }
  return true;
}

double BruteWinding(const Surface& s, const Vec3& p) {
  double sum = 0;
  for (std::size_t t = 0; t < s.TriangleCount(); ++t) {
    sum += internal::SolidAngle(p, Corner(s, t, 0), Corner(s, t, 1),
                                Corner(s, t, 2));
  }
  return sum / (4 * kPi);
}

// ---------------------------------------------------------------- sampling

struct Sampler {
  std::mt19937_64 rng{20240601};
  double Uniform(double a, double b) {
    return std::uniform_real_distribution<double>(a, b)(rng);
  }
  Vec3 InBox(const Box3& b, double grow) {
    Vec3 p;
    for (int k = 0; k < 3; ++k) {
      const double pad = grow * (b.max[k] - b.min[k]);
      p[k] = Uniform(b.min[k] - pad, b.max[k] + pad);
    }
    return p;
  }
  Vec3 Direction() {
    for (;;) {
      const Vec3 d{Uniform(-1, 1), Uniform(-1, 1), Uniform(-1, 1)};
      const double n = Norm(d);
      if (n > 0.1 && n < 1) return internal::Scale(d, 1 / n);
    }
  }
  /** A point on triangle t (barycentric uniform) and the triangle's unit
   * normal. */
  std::pair<Vec3, Vec3> OnTriangle(const Surface& s, std::size_t t) {
    double u = Uniform(0, 1), v = Uniform(0, 1);
    if (u + v > 1) u = 1 - u, v = 1 - v;
    const Vec3 a = Corner(s, t, 0), e1 = Sub(Corner(s, t, 1), a),
               e2 = Sub(Corner(s, t, 2), a);
    const Vec3 n = Cross(e1, e2);
    return {internal::Add(a, internal::Add(internal::Scale(e1, u),
                                           internal::Scale(e2, v))),
            internal::Scale(n, 1 / Norm(n))};
  }
  std::size_t Triangle(const Surface& s) {
    return std::uniform_int_distribution<std::size_t>(
        0, s.TriangleCount() - 1)(rng);
  }
};

// ---------------------------------------------------------------- checks

void ExpectClosestMatches(const Surface& s, const Bvh& bvh, const Vec3& p) {
  const ClosestHit want = BruteClosest(s, p);
  const ClosestHit got = bvh.Closest(p);
  ASSERT_GE(got.triangle, 0);
  EXPECT_NEAR(std::sqrt(got.distance2), std::sqrt(want.distance2),
              1e-12 * std::sqrt(want.distance2) + 1e-300);
  // The reported point is on the reported triangle with the reported weights.
  Vec3 q{};
  for (int k = 0; k < 3; ++k) {
    q = internal::Add(q,
                      internal::Scale(Corner(s, got.triangle, k), got.bary[k]));
  }
  EXPECT_LT(Norm(Sub(q, got.point)), 1e-12 * Diagonal(s) + 1e-14);
  EXPECT_NEAR(got.distance2, Norm2(Sub(p, got.point)),
              1e-15 * (1 + got.distance2));
}

void CheckClosest(const Surface& s, int far_points, int near_points) {
  const Bvh bvh(s);
  Sampler smp;
  const double diag = Diagonal(s);
  for (int i = 0; i < far_points; ++i)
    ExpectClosestMatches(s, bvh, smp.InBox(bvh.Bounds(), 0.3));
  for (int i = 0; i < near_points; ++i) {
    auto [p, n] = smp.OnTriangle(s, smp.Triangle(s));
    const double h = diag * std::pow(10.0, smp.Uniform(-9, -1)) *
                     (smp.Uniform(0, 1) < 0.5 ? -1 : 1);
    ExpectClosestMatches(s, bvh, internal::Add(p, internal::Scale(n, h)));
  }
}

void CheckRays(const Surface& s, int rays) {
  const Bvh bvh(s);
  Sampler smp;
  for (int i = 0; i < rays; ++i) {
    const Vec3 o = smp.InBox(bvh.Bounds(), 0.5),
               d = internal::Scale(smp.Direction(), smp.Uniform(0.1, 3));
    const double t_min = i % 3 == 0 ? smp.Uniform(0, 0.5) : 0.0;
    const double t_max = i % 4 == 0 ? smp.Uniform(0.5, 2)
                                    : std::numeric_limits<double>::infinity();
    const RayHit want = BruteFirstHit(s, o, d, t_min, t_max);
    const RayHit got = bvh.FirstHit(o, d, t_min, t_max);
    ASSERT_EQ(got.triangle, want.triangle) << "ray " << i;
    if (want.triangle >= 0) {
      EXPECT_EQ(got.t, want.t);
    }
  }
}

/** Hierarchical vs exact winding numbers at points at least 1% of the diagonal
 * away from the surface: the fast (beta = 2) value within fast_tol (mean within
 * fast_tol / 4), the beta = 16 value within 1e-3. */
void CheckWindingAgreement(const Surface& s, int points, double fast_tol) {
  const Bvh bvh(s);
  Sampler smp;
  const double diag = Diagonal(s);
  int checked = 0;
  double sum_err = 0;
  for (int i = 0; i < points; ++i) {
    const Vec3 p = smp.InBox(bvh.Bounds(), 0.2);
    if (bvh.Closest(p).distance2 < 1e-4 * diag * diag) continue;
    ++checked;
    const double exact = BruteWinding(s, p);
    EXPECT_NEAR(bvh.WindingNumber(p), exact, fast_tol)
        << p[0] << " " << p[1] << " " << p[2];
    EXPECT_NEAR(bvh.WindingNumberWithBeta(p, 16), exact, 1e-3);
    EXPECT_NEAR(bvh.WindingNumberWithBeta(p, 1e9), exact, 1e-12);
    sum_err += std::fabs(bvh.WindingNumber(p) - exact);
  }
  EXPECT_GT(checked, points / 2);
  EXPECT_LT(sum_err / checked, fast_tol / 4);
}

// ---------------------------------------------------------------- tests

TEST(BvhKernels, ClosestPointMatchesIndependentFormula) {
  Sampler smp;
  for (int i = 0; i < 20000; ++i) {
    const Vec3 a = smp.InBox({{-1, -1, -1}, {1, 1, 1}}, 0),
               b = smp.InBox({{-1, -1, -1}, {1, 1, 1}}, 0);
    const Vec3 c = smp.InBox({{-1, -1, -1}, {1, 1, 1}}, 0),
               p = smp.InBox({{-2, -2, -2}, {2, 2, 2}}, 0);
    const auto tp = internal::ClosestPointOnTriangle(p, a, b, c);
    EXPECT_NEAR(Norm2(Sub(p, tp.point)), IndependentDistance2(p, a, b, c),
                1e-12);
    EXPECT_NEAR(tp.bary[0] + tp.bary[1] + tp.bary[2], 1.0, 1e-12);
    for (int k = 0; k < 3; ++k) EXPECT_GE(tp.bary[k], -1e-12);
  }
}

TEST(BvhKernels, DegenerateTriangleClosestPointIsOnAnEdge) {
  const Vec3 a{0, 0, 0}, b{1, 0, 0}, c{2, 0, 0};  // collinear
  const auto tp = internal::ClosestPointOnTriangle({1.5, 1, 0}, a, b, c);
  EXPECT_NEAR(tp.point[0], 1.5, 1e-15);
  EXPECT_NEAR(tp.point[1], 0.0, 1e-15);
  const auto tv =
      internal::ClosestPointOnTriangle({5, 5, 5}, a, a, a);  // a point
  EXPECT_EQ(tv.point, a);
}

TEST(BvhKernels, SolidAngleOfOctantIsPiOverTwo) {
  // The triangle (e_x, e_y, e_z) seen from the origin covers 1/8 of the sphere.
  EXPECT_NEAR(internal::SolidAngle({0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}),
              kPi / 2, 1e-14);
  EXPECT_NEAR(internal::SolidAngle({0, 0, 0}, {1, 0, 0}, {0, 0, 1}, {0, 1, 0}),
              -kPi / 2, 1e-14);
}

TEST(Bvh, EmptyAndInvalidInput) {
  const Bvh empty{Surface{}};
  EXPECT_EQ(empty.TriangleCount(), 0u);
  EXPECT_EQ(empty.Closest({0, 0, 0}).triangle, -1);
  EXPECT_EQ(empty.FirstHit({0, 0, 0}, {1, 0, 0}).triangle, -1);
  EXPECT_TRUE(empty.SegmentHits({0, 0, 0}, {1, 0, 0}).empty());
  EXPECT_TRUE(empty.BoxTriangles({{-1, -1, -1}, {1, 1, 1}}).empty());
  EXPECT_EQ(empty.WindingNumber({0, 0, 0}), 0.0);
  Surface s = Cube12();
  s.triangles.insert(s.triangles.end(),
                     {0, 1, 99});  // out-of-range vertex: left out
  s.triangles.insert(s.triangles.end(),
                     {0, 0, 1});  // zero area: kept, harmless
  const Bvh bvh(s);
  EXPECT_EQ(bvh.TriangleCount(), 14u);
  for (uint32_t t : bvh.BoxTriangles({{-1, -1, -1}, {2, 2, 2}}))
    EXPECT_NE(t, 12u);
  EXPECT_NEAR(bvh.WindingNumber({0.5, 0.5, 0.5}), 1.0, 1e-12);
  EXPECT_EQ(bvh.Closest({-1, 0, 0}).distance2, 1.0);
}

TEST(Bvh, BoundsAreExact) {
  const Bvh bvh(Torus(40, 20));
  const Box3 b = bvh.Bounds();
  EXPECT_DOUBLE_EQ(b.max[2], 0.35 * std::sin(2 * kPi * 5 / 20));
  EXPECT_DOUBLE_EQ(b.max[0], 1.35);
}

TEST(Bvh, ClosestMatchesBruteForceOnShapes) {
  CheckClosest(Icosphere(3), 300, 300);
  CheckClosest(Cube12(), 300, 300);
  CheckClosest(Torus(60, 30), 300, 300);
}

TEST(Bvh, ClosestRespectsMaxDistance) {
  const Surface s = Icosphere(2);
  const Bvh bvh(s);
  EXPECT_EQ(bvh.Closest({0, 0, 3}, 3.9).triangle, -1);  // distance 2
  EXPECT_GE(bvh.Closest({0, 0, 3}, 4.1).triangle, 0);
  EXPECT_EQ(bvh.Closest({0, 0, 0}, 0.5).triangle, -1);
  // A triangle at exactly max distance counts: the vertex (0, 0, 1) at
  // distance 2.
  const Surface ico = Icosphere(0);
  const Bvh b0(ico);
  const Vec3 v = Vertex(ico, 0);
  const Vec3 p =
      internal::Scale(v, 2.0);  // closest point is the vertex, distance |v|
  EXPECT_GE(b0.Closest(p, Norm2(Sub(p, v))).triangle, 0);
}

TEST(Bvh, ClosestTieGoesToLowestId) {
  const Surface s = Cube12();
  const Bvh bvh(s);
  // The corner (0,0,0) is the closest point of 6 triangles for a point on the
  // diagonal.
  const ClosestHit h = bvh.Closest({-1, -1, -1});
  EXPECT_EQ(h.triangle, BruteClosest(s, {-1, -1, -1}).triangle);
  EXPECT_EQ(h.triangle, 0);
}

TEST(Bvh, FirstHitMatchesBruteForce) {
  CheckRays(Icosphere(3), 500);
  CheckRays(Torus(60, 30), 500);
  CheckRays(Cube12(), 300);
}

TEST(Bvh, FirstHitBothWaysFromInside) {
  const Surface s = Icosphere(3);
  const Bvh bvh(s);
  Sampler smp;
  for (int i = 0; i < 200; ++i) {
    const Vec3 o = internal::Scale(smp.Direction(), 0.5 * smp.Uniform(0, 1)),
               d = smp.Direction();
    const auto hits = bvh.FirstHitBothWays(o, d);
    ASSERT_GE(hits[0].triangle, 0);
    ASSERT_GE(hits[1].triangle, 0);
    EXPECT_GT(hits[0].t, 0);
    EXPECT_LT(hits[1].t, 0);
    EXPECT_EQ(hits[0].triangle, BruteFirstHit(s, o, d, 0, 1e300).triangle);
    EXPECT_EQ(-hits[1].t,
              BruteFirstHit(s, o, internal::Scale(d, -1), 0, 1e300).t);
    const Vec3 hp = internal::Add(o, internal::Scale(d, hits[0].t));
    EXPECT_NEAR(Norm(hp), 1.0, 0.02);  // on the (faceted) unit sphere
  }
}

TEST(Bvh, RaysThroughEdgesAndVerticesNeverSlipThrough) {
  // Radial rays through every vertex and edge midpoint of a closed convex mesh
  // must hit (the watertight test hits a shared edge/vertex in at least one
  // triangle).
  const Surface s = Icosphere(2);
  const Bvh bvh(s);
  for (std::size_t t = 0; t < s.TriangleCount(); ++t) {
    const Vec3 a = Corner(s, t, 0), b = Corner(s, t, 1);
    for (const Vec3& target : {a, internal::Scale(internal::Add(a, b), 0.5)}) {
      const RayHit out = bvh.FirstHit({0, 0, 0}, target);
      ASSERT_GE(out.triangle, 0)
          << "ray from the centre through triangle " << t;
      EXPECT_NEAR(out.t, 1.0, 1e-12);
      const Vec3 o = internal::Scale(target, 3.0 / Norm(target));
      const RayHit in = bvh.FirstHit(o, internal::Scale(o, -1.0));
      ASSERT_GE(in.triangle, 0) << "ray from outside through triangle " << t;
      EXPECT_GE(bvh.SegmentHits(o, internal::Scale(o, -1.0)).size(), 2u);
    }
  }
}

TEST(Bvh, SegmentHitsMatchBruteForce) {
  for (const Surface& s : {Icosphere(3), Torus(60, 30)}) {
    const Bvh bvh(s);
    Sampler smp;
    for (int i = 0; i < 300; ++i) {
      const Vec3 a = smp.InBox(bvh.Bounds(), 0.3),
                 b = smp.InBox(bvh.Bounds(), 0.3);
      const auto want = BruteSegment(s, a, b);
      const auto got = bvh.SegmentHits(a, b);
      ASSERT_EQ(got.size(), want.size());
      for (std::size_t k = 0; k < got.size(); ++k) {
        EXPECT_EQ(got[k].t, want[k].first);
        EXPECT_EQ(got[k].triangle, want[k].second);
        if (k > 0) {
          EXPECT_LE(got[k - 1].t, got[k].t);
        }
      }
    }
  }
}

TEST(Bvh, SegmentHitCountsOnSphere) {
  const Bvh bvh(Icosphere(3));
  Sampler smp;
  for (int i = 0; i < 100; ++i) {
    const Vec3 d = smp.Direction();
    EXPECT_EQ(bvh.SegmentHits({0, 0, 0}, internal::Scale(d, 2)).size(), 1u);
    EXPECT_EQ(
        bvh.SegmentHits(internal::Scale(d, -2), internal::Scale(d, 2)).size(),
        2u);
    EXPECT_EQ(bvh.SegmentHits({0, 0, 0}, internal::Scale(d, 0.5)).size(), 0u);
  }
}

TEST(Bvh, BoxTrianglesMatchBruteForceSat) {
  for (const Surface& s : {Icosphere(3), Torus(40, 20), Cube12()}) {
    const Bvh bvh(s);
    Sampler smp;
    for (int i = 0; i < 400; ++i) {
      const Vec3 c = smp.InBox(bvh.Bounds(), 0.1);
      const double h = Diagonal(s) * std::pow(10.0, smp.Uniform(-3, -0.5));
      const Box3 box{{c[0] - h * smp.Uniform(0.2, 1),
                      c[1] - h * smp.Uniform(0.2, 1), c[2] - h},
                     {c[0] + h, c[1] + h * smp.Uniform(0.2, 1),
                      c[2] + h * smp.Uniform(0.2, 1)}};
      std::vector<uint32_t> want;
      for (std::size_t t = 0; t < s.TriangleCount(); ++t) {
        const Vec3 tri[3] = {Corner(s, t, 0), Corner(s, t, 1), Corner(s, t, 2)};
        if (BruteSat(tri, box)) want.push_back(uint32_t(t));
      }
      EXPECT_EQ(bvh.BoxTriangles(box), want);
      EXPECT_EQ(bvh.BoxOverlapsAny(box), !want.empty());
    }
  }
}

TEST(Bvh, BoxTouchingCounts) {
  const Bvh bvh(Cube12());
  // Box [1,2]^3 touches the cube only at the corner (1,1,1): triangles using
  // vertex 7.
  EXPECT_EQ(bvh.BoxTriangles({{1, 1, 1}, {2, 2, 2}}),
            (std::vector<uint32_t>{2, 3, 6, 7, 10, 11}));
  EXPECT_TRUE(bvh.BoxOverlapsAny({{1, 1, 1}, {2, 2, 2}}));
  EXPECT_FALSE(bvh.BoxOverlapsAny({{1.0000001, 1, 1}, {2, 2, 2}}));
  // A box strictly inside the cube overlaps no triangle; an empty box nothing.
  EXPECT_FALSE(bvh.BoxOverlapsAny({{0.1, 0.1, 0.1}, {0.9, 0.9, 0.9}}));
  EXPECT_TRUE(bvh.BoxTriangles(Box3{}).empty());
  // A flat box in the plane z = 1 hits the top-face triangle below the diagonal
  // y = x.
  EXPECT_EQ(bvh.BoxTriangles({{0.6, 0.1, 1}, {0.7, 0.2, 1}}),
            (std::vector<uint32_t>{2}));
}

TEST(Bvh, WindingNumberHierarchicalMatchesExact) {
  CheckWindingAgreement(Icosphere(4), 300, 0.1);
  CheckWindingAgreement(Torus(100, 50), 300, 0.1);
  CheckWindingAgreement(WithoutTriangles(Icosphere(4), {1, 2, 3, 100, 2000}),
                        300, 0.1);
}

TEST(Bvh, InsideOutsideAtOneMillionthOfDiagonal) {
  for (const Surface& s : {Icosphere(4), Torus(100, 50), Cube12()}) {
    const Bvh bvh(s);
    Sampler smp;
    const double eps = 1e-6 * Diagonal(s);
    for (int i = 0; i < 2000; ++i) {
      auto [p, n] = smp.OnTriangle(s, smp.Triangle(s));
      EXPECT_TRUE(bvh.Inside(internal::Sub(p, internal::Scale(n, eps))));
      EXPECT_FALSE(bvh.Inside(internal::Add(p, internal::Scale(n, eps))));
    }
  }
}

TEST(Bvh, InsideWithHoles) {
  // Cube without its top face (z = 1): still inside below, outside around it.
  const Bvh open_cube(WithoutTriangles(Cube12(), {2, 3}));
  EXPECT_NEAR(open_cube.WindingNumber({0.5, 0.5, 0.5}), 5.0 / 6.0, 1e-12);
  Sampler smp;
  for (int i = 0; i < 500; ++i) {
    const Vec3 p{smp.Uniform(0.05, 0.95), smp.Uniform(0.05, 0.95),
                 smp.Uniform(0.05, 0.7)};
    EXPECT_TRUE(open_cube.Inside(p));
    EXPECT_FALSE(open_cube.Inside({p[0] + 1.1, p[1], p[2]}));
  }
  // Icosphere with a few triangles removed.
  const Surface ico = Icosphere(3);
  const Bvh holed(WithoutTriangles(ico, {0, 1, 2, 300, 1000}));
  for (int i = 0; i < 500; ++i) {
    const Vec3 d = smp.Direction();
    EXPECT_TRUE(holed.Inside(internal::Scale(d, smp.Uniform(0, 0.9))));
    EXPECT_FALSE(holed.Inside(internal::Scale(d, smp.Uniform(1.1, 3))));
  }
}

TEST(Bvh, OverlappingShellsAreAUnion) {
  const Bvh bvh(Merge(Icosphere(3, {0, 0, 0}), Icosphere(3, {1, 0, 0})));
  EXPECT_NEAR(bvh.WindingNumberWithBeta({0.5, 0, 0}, 16), 2.0,
              1e-3);  // in both
  EXPECT_NEAR(bvh.WindingNumberWithBeta({-0.5, 0, 0}, 16), 1.0,
              1e-3);  // first only
  EXPECT_NEAR(bvh.WindingNumberWithBeta({1.5, 0, 0}, 16), 1.0,
              1e-3);  // second only
  EXPECT_NEAR(bvh.WindingNumberWithBeta({0.5, 2, 0}, 16), 0.0, 1e-3);
  EXPECT_NEAR(bvh.WindingNumber({0.5, 0, 0}), 2.0, 0.1);
  EXPECT_NEAR(bvh.WindingNumber({0.5, 2, 0}), 0.0, 0.1);
  Sampler smp;
  for (int i = 0; i < 500; ++i) {
    const Vec3 p = smp.InBox({{-1.5, -1.5, -1.5}, {2.5, 1.5, 1.5}}, 0);
    const double d0 = Norm(p), d1 = Norm(Sub(p, {1, 0, 0}));
    if (std::fabs(d0 - 1) < 0.02 || std::fabs(d1 - 1) < 0.02)
      continue;  // faceting band
    EXPECT_EQ(bvh.Inside(p), d0 < 1 || d1 < 1)
        << p[0] << " " << p[1] << " " << p[2];
  }
}

TEST(Bvh, CorpusModelsMatchBruteForce) {
  const std::vector<std::string> models = CorpusModels();
  if (models.empty()) HEX_REQUIRE_TOOL_OR_SKIP("no corpus at " << HEXMESH_SHARED_DIR);
  int loaded = 0;
  for (const std::string& path : models) {
    SCOPED_TRACE(path);
    Surface s;
    if (!LoadBinaryStl(path, s))
      continue;  // ASCII files: the io/ reader's tests cover them
    ++loaded;
    CheckClosest(s, 40, 40);
    CheckRays(s, 40);
    CheckWindingAgreement(s, 30, 0.1);
  }
  EXPECT_GT(loaded, 10);
}

// ------------------------------------------- exact closest point and cursor

/** Brute force with Closest's exact contract: distance within max_d2
 * (inclusive), ties to the lowest id (the loop is in id order). */
ClosestHit BruteClosestWithin(const Surface& s, const Vec3& p, double max_d2) {
  ClosestHit best;
  double bound = max_d2;
  for (std::size_t t = 0; t < s.TriangleCount(); ++t) {
    const auto tp = internal::ClosestPointOnTriangle(
        p, Corner(s, t, 0), Corner(s, t, 1), Corner(s, t, 2));
    const double d2 = Norm2(Sub(p, tp.point));
    if (d2 < bound || (d2 == bound && best.triangle < 0)) {
      bound = d2;
      best = {int32_t(t), tp.point, tp.bary, d2};
    }
  }
  return best;
}

/** Bit-identical hits (the cursor promises exactly Closest's answer). */
void ExpectSameHit(const ClosestHit& got, const ClosestHit& want,
                   const Vec3& p) {
  SCOPED_TRACE(::testing::Message()
               << "p = " << p[0] << " " << p[1] << " " << p[2]);
  ASSERT_EQ(got.triangle, want.triangle);
  EXPECT_EQ(got.distance2, want.distance2);
  if (want.triangle < 0) return;
  EXPECT_EQ(got.point, want.point);
  EXPECT_EQ(got.bary, want.bary);
}

/** Flat n x n grid of unit squares in z = 0, two triangles each, with every
 * triangle listed twice (duplicates get the higher ids): every vertex, edge
 * and duplicate is a tie. */
Surface DuplicatedGrid(int n) {
  Surface s;
  for (int j = 0; j <= n; ++j) {
    for (int i = 0; i <= n; ++i) AddVertex(s, {double(i), double(j), 0});
  }
  auto v = [&](int i, int j) { return uint32_t(j * (n + 1) + i); };
  for (int copy = 0; copy < 2; ++copy) {
    for (int j = 0; j < n; ++j) {
      for (int i = 0; i < n; ++i) {
        s.triangles.insert(s.triangles.end(),
                           {v(i, j), v(i + 1, j), v(i + 1, j + 1), v(i, j),
                            v(i + 1, j + 1), v(i, j + 1)});
      }
    }
  }
  return s;
}

/** Points where ties happen: vertices, edge midpoints, square centres and
 * diagonals of the grid, lifted off the plane by 0, 0.5 or 3, plus points
 * beyond its border. */
std::vector<Vec3> GridTiePoints(int n) {
  std::vector<Vec3> pts;
  for (double z : {0.0, 0.5, -3.0}) {
    for (int j = -2; j <= 2 * n + 2; ++j) {
      for (int i = -2; i <= 2 * n + 2; ++i)
        pts.push_back({i * 0.5, j * 0.5, z});
    }
  }
  return pts;
}

TEST(BvhClosestExact, MatchesBruteForceBitForBitOnTies) {
  const Surface s = DuplicatedGrid(6);
  const Bvh bvh(s);
  ClosestQuery cursor(bvh);
  for (const Vec3& p : GridTiePoints(6)) {
    const ClosestHit want = BruteClosestWithin(s, p, 1e300);
    ExpectSameHit(bvh.Closest(p), want, p);
    ExpectSameHit(cursor.Closest(p), want, p);
    // Duplicates never win: the first copy has the lower id.
    EXPECT_LT(want.triangle, int32_t(s.TriangleCount() / 2));
  }
}

TEST(BvhClosestExact, MatchesBruteForceOnCubeCornersAndEdges) {
  Surface s = Cube12();
  s = Merge(s, Cube12());  // every triangle duplicated
  const Bvh bvh(s);
  ClosestQuery cursor(bvh);
  std::vector<Vec3> pts;
  for (double x : {-1.0, 0.0, 0.5, 1.0, 2.0}) {
    for (double y : {-1.0, 0.0, 0.5, 1.0, 2.0}) {
      for (double z : {-0.5, 0.0, 0.25, 0.5, 1.0, 1.5})
        pts.push_back({x, y, z});
    }
  }
  for (const Vec3& p : pts) {
    const ClosestHit want = BruteClosestWithin(s, p, 1e300);
    ExpectSameHit(bvh.Closest(p), want, p);
    ExpectSameHit(cursor.Closest(p), want, p);
  }
}

/** ClosestMany against Closest, one point at a time, bit for bit. */
void ExpectManyEqualsClosest(const Bvh& bvh, const std::vector<Vec3>& pts,
                             double max_d2) {
  std::vector<ClosestHit> got(pts.size());
  bvh.ClosestMany(pts.data(), pts.size(), got.data(), max_d2);
  for (std::size_t i = 0; i < pts.size(); ++i)
    ExpectSameHit(got[i], bvh.Closest(pts[i], max_d2), pts[i]);
}

/** Random, near-surface and on-vertex points in random order, through every
 * entry point (Closest, the cursor, ClosestMany), with and without a distance
 * limit. */
void CheckClosestAgainstBrute(const Surface& s, int count) {
  const Bvh bvh(s);
  ClosestQuery cursor(bvh);
  Sampler smp;
  const double diag = Diagonal(s);
  std::vector<Vec3> pts;
  for (int i = 0; i < count; ++i) {
    Vec3 p;
    switch (i % 3) {
      case 0:
        p = smp.InBox(bvh.Bounds(), 0.3);
        break;
      case 1: {
        auto [q, n] = smp.OnTriangle(s, smp.Triangle(s));
        p = internal::Add(q,
                          internal::Scale(n, diag * smp.Uniform(-1e-3, 1e-3)));
        break;
      }
      default:
        p = Corner(s, smp.Triangle(s), i % 2);
    }
    const double max_d2 =
        i % 4 == 0 ? std::pow(diag * smp.Uniform(0, 0.01), 2) : 1e300;
    const ClosestHit want = BruteClosestWithin(s, p, max_d2);
    ExpectSameHit(bvh.Closest(p, max_d2), want, p);
    ExpectSameHit(cursor.Closest(p, max_d2), want, p);
    pts.push_back(p);
  }
  ExpectManyEqualsClosest(bvh, pts, 1e300);
}

TEST(BvhClosestExact, RandomPointsMatchBruteForce) {
  CheckClosestAgainstBrute(Icosphere(3), 600);
  CheckClosestAgainstBrute(Torus(60, 30), 600);
  Surface two = Merge(Icosphere(2), Icosphere(2, {0.3, 0, 0}, 0.9));
  two = Merge(two, Icosphere(2));  // an exact duplicate shell
  CheckClosestAgainstBrute(two, 600);
}

TEST(BvhClosestExact, CursorEqualsClosestInGridSweeps) {
  // The pipeline's pattern: grid nodes in x-fastest order, a narrow band
  // limit (many misses) and an unlimited pass, on one cursor throughout.
  const Surface s = Torus(120, 60);
  const Bvh bvh(s);
  ClosestQuery cursor(bvh);
  const Box3 b = bvh.Bounds();
  const int n = 40;
  long hits = 0, misses = 0;
  for (double band : {0.05, 1e300}) {
    for (int k = 0; k <= n / 4; ++k) {
      for (int j = 0; j <= n; ++j) {
        for (int i = 0; i <= n; ++i) {
          const Vec3 p{b.min[0] + (b.max[0] - b.min[0]) * i / n,
                       b.min[1] + (b.max[1] - b.min[1]) * j / n,
                       b.min[2] + (b.max[2] - b.min[2]) * 4 * k / n};
          const double max_d2 = band * band;
          const ClosestHit want = bvh.Closest(p, max_d2);
          ExpectSameHit(cursor.Closest(p, max_d2), want, p);
          (want.triangle < 0 ? misses : hits) += 1;
        }
      }
    }
  }
  EXPECT_GT(misses, 1000);  // the band really limits
  EXPECT_GT(hits, 20000);
}

TEST(BvhClosestExact, CursorEqualsClosestOnCoherentNearSurfacePoints) {
  // Near-surface points ordered along the torus (as a sweep over the surface
  // issues them): the cursor keeps re-anchoring to neighbouring subtrees and
  // re-measuring its path; every answer must still be Closest's, bit for bit.
  const Surface s = Torus(200, 100);
  const Bvh bvh(s);
  ClosestQuery cursor(bvh);
  Sampler smp;
  const double diag = Diagonal(s);
  long anchored_region_changes = 0;
  int32_t last = -1;
  for (std::size_t t = 0; t < s.TriangleCount(); t += 2) {
    auto [q, n] = smp.OnTriangle(s, t);
    const Vec3 p =
        internal::Add(q, internal::Scale(n, diag * smp.Uniform(-2e-3, 2e-3)));
    const ClosestHit want = bvh.Closest(p);
    ExpectSameHit(cursor.Closest(p), want, p);
    anchored_region_changes += want.triangle / 64 != last / 64;
    last = want.triangle;
  }
  EXPECT_GT(anchored_region_changes, 100);
  // A surface listed twice: every answer is a tie between the two copies.
  const Surface small = Torus(60, 30), twice = Merge(small, small);
  const Bvh bvh2(twice);
  ClosestQuery cursor2(bvh2);
  for (std::size_t t = 0; t < small.TriangleCount(); ++t) {
    const Vec3 p = smp.OnTriangle(small, t).first;
    const ClosestHit want = BruteClosestWithin(twice, p, 1e300);
    ExpectSameHit(bvh2.Closest(p), want, p);
    ExpectSameHit(cursor2.Closest(p), want, p);
    EXPECT_LT(want.triangle, int32_t(small.TriangleCount()));
  }
}

TEST(BvhClosestExact, CursorSurvivesJumpsResetAndEmptyTrees) {
  const Surface s = Torus(40, 20);
  const Bvh bvh(s);
  ClosestQuery cursor(bvh);
  Sampler smp;
  for (int i = 0; i < 400; ++i) {
    // Alternate between two far-apart regions, sometimes after a Reset.
    const double side = i % 2 ? 1.0 : -1.0;
    const Vec3 p{side * smp.Uniform(0.6, 1.4), smp.Uniform(-0.2, 0.2),
                 smp.Uniform(-0.5, 0.5)};
    if (i % 7 == 0) cursor.Reset();
    ExpectSameHit(cursor.Closest(p), BruteClosestWithin(s, p, 1e300), p);
  }
  const Bvh empty{Surface{}};
  ClosestQuery none(empty);
  EXPECT_EQ(none.Closest({0, 0, 0}).triangle, -1);
  const Surface one =
      WithoutTriangles(Cube12(), {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11});
  const Bvh single(one);
  ClosestQuery cur1(single);
  for (const Vec3& p : GridTiePoints(1))
    ExpectSameHit(cur1.Closest(p), BruteClosestWithin(one, p, 1e300), p);
}

TEST(BvhClosestExact, ClosestManyEqualsClosestPointByPoint) {
  // Scattered, near-surface, tie and non-finite points, in an order with no
  // coherence, with and without a distance limit.
  const double kNan = std::numeric_limits<double>::quiet_NaN();
  const double kInf = std::numeric_limits<double>::infinity();
  std::vector<Surface> shapes = {Torus(60, 30), DuplicatedGrid(6),
                                 Merge(Cube12(), Cube12())};
  for (const Surface& s : shapes) {
    const Bvh bvh(s);
    Sampler smp;
    std::vector<Vec3> pts;
    for (int i = 0; i < 1500; ++i) pts.push_back(smp.InBox(bvh.Bounds(), 0.3));
    for (int i = 0; i < 1500; ++i) {
      const auto [q, n] = smp.OnTriangle(s, smp.Triangle(s));
      pts.push_back(
          internal::Add(q, internal::Scale(n, smp.Uniform(-1e-3, 1e-3))));
    }
    for (const Vec3& q : GridTiePoints(6)) pts.push_back(q);
    pts.push_back({kNan, 0, 0});
    pts.push_back({0, kInf, 0});
    pts.push_back({1e35, -1e35, 0});
    std::shuffle(pts.begin(), pts.end(), smp.rng);
    ExpectManyEqualsClosest(bvh, pts, kInf);
    ExpectManyEqualsClosest(bvh, pts, 0.01);
    ExpectManyEqualsClosest(bvh, {}, kInf);  // nothing to do
  }
  const Bvh empty;
  std::vector<ClosestHit> got(2);
  const Vec3 two[2] = {{0, 0, 0}, {1, 1, 1}};
  empty.ClosestMany(two, 2, got.data());
  EXPECT_EQ(got[0].triangle, -1);
  EXPECT_EQ(got[1].triangle, -1);
}

TEST(BvhClosestExact, SmallModelsFarFromTheOriginMatchBruteForce) {
  // The 4-wide closest-point tree compares float distances from the point
  // rounded to float: far from the origin that rounding (~0.06 here) dwarfs
  // the model (radius 1e-3). Its bound must still never skip the answer; and
  // at 1e-20 the float squares underflow.
  for (const auto& [centre, radius] :
       std::vector<std::pair<Vec3, double>>{{{1e6, -2e6, 3e5}, 1e-3},
                                            {{0, 0, 0}, 1e-20},
                                            {{-7.5, 1e3, 0.25}, 1e-6}}) {
    CheckClosestAgainstBrute(Icosphere(3, centre, radius), 900);
  }
}

TEST(BvhBuild, DeterministicAndIndependentOfInputCopies) {
  // Two builds of the same input answer every query identically, and the
  // winding number (which depends on the cluster structure) too.
  const Surface s = Torus(90, 45);
  const Bvh a(s), b(s);
  Sampler smp;
  for (int i = 0; i < 300; ++i) {
    const Vec3 p = smp.InBox(a.Bounds(), 0.2);
    ExpectSameHit(a.Closest(p), b.Closest(p), p);
    EXPECT_EQ(a.WindingNumber(p), b.WindingNumber(p));
  }
}

TEST(BvhBuild, HugeAndTinyCoordinatesStayIndexed) {
  // Beyond the float range the build clamps its boxes; queries must still see
  // every triangle.
  Surface s;
  const double big = 1e200;
  AddVertex(s, {big, 0, 0});
  AddVertex(s, {big, 1, 0});
  AddVertex(s, {big, 0, 1});
  AddVertex(s, {-1e-300, 0, 0});
  AddVertex(s, {1e-300, 1e-300, 0});
  AddVertex(s, {0, 0, 1e-300});
  s.triangles = {0, 1, 2, 3, 4, 5};
  for (int i = 0; i < 5; ++i) {  // a few more, so the tree has inner nodes
    const uint32_t a = AddVertex(s, {double(i), 5, 0});
    const uint32_t b = AddVertex(s, {double(i) + 1, 5, 0});
    const uint32_t c = AddVertex(s, {double(i), 6, 0});
    s.triangles.insert(s.triangles.end(), {a, b, c});
  }
  const Bvh bvh(s);
  EXPECT_EQ(bvh.Closest({big * 1.5, 0.2, 0.2}).triangle, 0);
  EXPECT_EQ(bvh.Closest({0, 0, 0}).triangle, 1);
  EXPECT_EQ(bvh.FirstHit({big, 0.2, 0.2}, {-1, 0.001, 0}).triangle, -1);
  EXPECT_EQ(bvh.BoxTriangles({{big, 0, 0}, {big, 0.5, 0.5}}),
            std::vector<uint32_t>{0});
}

}  // namespace
}  // namespace hex::geometry
