// Tests of feature identification (SF / CL / CV, paper section 2.1) on shapes
// generated here with known answers, and on public CAD models checked against
// an independent union-find / dihedral-angle count written in this file.
#include "core/features/features.h"

#include <gtest/gtest.h>

#include "common/surface_builder.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <functional>
#include <map>
#include <numeric>
#include <set>
#include <string>
#include <vector>

namespace hex::features {
namespace {

using P3 = geometry::Vec3;
using geometry::Cross;
using geometry::Dot;
using geometry::Sub;
using testing::SurfaceBuilder;
constexpr double kPi = 3.14159265358979323846;



// Boundary of a union of unit voxels (fine grid), each boundary face as 2
// triangles.
Surface VoxelSurface(int nx, int ny, int nz,
                     const std::function<bool(int, int, int)>& full) {
  auto filled = [&](int i, int j, int k) {
    return i >= 0 && j >= 0 && k >= 0 && i < nx && j < ny && k < nz &&
           full(i, j, k);
  };
  SurfaceBuilder b;
  for (int i = 0; i < nx; ++i)
    for (int j = 0; j < ny; ++j)
      for (int k = 0; k < nz; ++k) {
        if (!filled(i, j, k)) continue;
        for (int a = 0; a < 3; ++a)
          for (int s = -1; s <= 1; s += 2) {
            int d[3] = {0, 0, 0};
            d[a] = s;
            if (filled(i + d[0], j + d[1], k + d[2])) continue;
            int u = (a + 1) % 3, w = (a + 2) % 3;
            P3 base = {double(i), double(j), double(k)};
            if (s > 0) base[a] += 1;
            P3 p1 = base, p2 = base, p3 = base;
            p1[u] += 1;
            p2[u] += 1;
            p2[w] += 1;
            p3[w] += 1;
            P3 out = {0, 0, 0};
            out[a] = s;
            b.AddQuad(base, p1, p2, p3, out);
          }
      }
  return b.Build();
}

// Closed cylinder, axis z, radius 1, height 2, `n` segments, `rows` rows on the
// side.
Surface Cylinder(int n, int rows) {
  SurfaceBuilder b;
  auto ring = [&](int i, double z) {
    double a = 2 * kPi * (i % n) / n;
    return P3{std::cos(a), std::sin(a), z};
  };
  for (int i = 0; i < n; ++i) {
    b.Add({0, 0, 0}, ring(i, 0), ring(i + 1, 0), {0, 0, -1});
    b.Add({0, 0, 2}, ring(i, 2), ring(i + 1, 2), {0, 0, 1});
    for (int r = 0; r < rows; ++r) {
      double z0 = 2.0 * r / rows, z1 = 2.0 * (r + 1) / rows;
      P3 out = ring(i, 0);
      out[2] = 0;
      b.AddQuad(ring(i, z0), ring(i + 1, z0), ring(i + 1, z1), ring(i, z1),
                out);
    }
  }
  return b.Build();
}

using testing::UvSphere;

// ---- independent reference: union-find over an edge map, dihedral counts
// -------------

struct Reference {
  std::size_t surfaces = 0, feature_edges = 0, dihedral_edges = 0, corners = 0;
};

Reference ReferenceCounts(const Surface& s, double angle_deg) {
  const std::size_t nt = s.TriangleCount();
  std::vector<P3> n(nt);
  auto pos = [&](uint32_t v) {
    return P3{s.positions[3 * v], s.positions[3 * v + 1],
              s.positions[3 * v + 2]};
  };
  for (std::size_t t = 0; t < nt; ++t) {
    P3 a = pos(s.triangles[3 * t]);
    P3 c = Cross(Sub(pos(s.triangles[3 * t + 1]), a),
                 Sub(pos(s.triangles[3 * t + 2]), a));
    double l = std::sqrt(Dot(c, c));
    n[t] = {c[0] / l, c[1] / l, c[2] / l};
  }
  std::map<std::pair<uint32_t, uint32_t>, std::vector<uint32_t>> edges;
  for (uint32_t t = 0; t < nt; ++t)
    for (int k = 0; k < 3; ++k) {
      uint32_t a = s.triangles[3 * t + k], b = s.triangles[3 * t + (k + 1) % 3];
      edges[{std::min(a, b), std::max(a, b)}].push_back(t);
    }
  std::vector<uint32_t> parent(nt);
  std::iota(parent.begin(), parent.end(), 0u);
  std::function<uint32_t(uint32_t)> find = [&](uint32_t x) {
    return parent[x] == x ? x : parent[x] = find(parent[x]);
  };
  Reference r;
  for (const auto& [e, ts] : edges) {
    if (ts.size() != 2) continue;
    double ang =
        std::acos(std::clamp(Dot(n[ts[0]], n[ts[1]]), -1.0, 1.0)) * 180 / kPi;
    if (ang < angle_deg) parent[find(ts[0])] = find(ts[1]);
  }
  for (uint32_t t = 0; t < nt; ++t) r.surfaces += find(t) == t;
  std::map<uint32_t, std::vector<uint32_t>> cl_nbrs;
  for (const auto& [e, ts] : edges) {
    bool dihedral =
        ts.size() != 2 ||
        std::acos(std::clamp(Dot(n[ts[0]], n[ts[1]]), -1.0, 1.0)) * 180 / kPi >=
            angle_deg;
    r.dihedral_edges += dihedral;
    // A CL separates two SF, or is sharp inside one SF (a crease that fades out).
    if (ts.size() == 2 && find(ts[0]) == find(ts[1]) && !dihedral) continue;
    ++r.feature_edges;
    cl_nbrs[e.first].push_back(e.second);
    cl_nbrs[e.second].push_back(e.first);
  }
  for (const auto& [v, nb] : cl_nbrs) {
    bool corner = nb.size() != 2;
    if (nb.size() == 2) {
      P3 d1 = Sub(pos(v), pos(nb[0])), d2 = Sub(pos(nb[1]), pos(v));
      double ang = std::acos(std::clamp(
          Dot(d1, d2) / std::sqrt(Dot(d1, d1) * Dot(d2, d2)), -1.0, 1.0));
      corner = ang * 180 / kPi > angle_deg;
    }
    r.corners += corner;
  }
  return r;
}

// Structural invariants every Features must satisfy.
void CheckConsistent(const Surface& s, const Features& f) {
  ASSERT_EQ(f.surface_id.size(), s.TriangleCount());
  for (uint32_t id : f.surface_id) ASSERT_LT(id, f.surfaces);
  const std::size_t ne = f.FeatureEdgeCount();
  ASSERT_EQ(f.edges.size(), 2 * ne);
  ASSERT_EQ(f.curve_offsets.size(), f.CurveCount() + 1);
  ASSERT_TRUE(std::is_sorted(f.corners.begin(), f.corners.end()));
  std::map<std::pair<uint32_t, uint32_t>, uint32_t> edge_index;
  for (uint32_t e = 0; e < ne; ++e)
    edge_index[{f.edges[2 * e], f.edges[2 * e + 1]}] = e;
  ASSERT_EQ(edge_index.size(), ne);
  std::vector<int> covered(ne, 0);
  std::set<uint32_t> corners(f.corners.begin(), f.corners.end());
  for (std::size_t c = 0; c < f.CurveCount(); ++c) {
    uint32_t b = f.curve_offsets[c], e = f.curve_offsets[c + 1];
    ASSERT_GE(e - b, 2u);
    uint32_t first = f.curve_vertices[b], last = f.curve_vertices[e - 1];
    EXPECT_EQ(f.curve_closed[c] != 0, first == last);
    if (!corners.count(first)) {
      EXPECT_TRUE(f.curve_closed[c]) << "open curve not ending at CV";
    }
    if (!corners.count(last)) {
      EXPECT_TRUE(f.curve_closed[c]);
    }
    for (uint32_t i = b; i + 1 < e; ++i) {
      uint32_t u = f.curve_vertices[i], v = f.curve_vertices[i + 1];
      auto it = edge_index.find({std::min(u, v), std::max(u, v)});
      ASSERT_NE(it, edge_index.end()) << "curve step is not a CL edge";
      ++covered[it->second];
      EXPECT_EQ(f.edge_curve[it->second], c);
      if (i > b) {
        EXPECT_FALSE(corners.count(u)) << "CV inside a curve";
      }
    }
  }
  for (uint32_t e = 0; e < ne; ++e) EXPECT_EQ(covered[e], 1) << "edge " << e;
}

struct Counts {
  std::size_t surfaces, curves, closed, corners;
};

Counts CountsOf(const Features& f) {
  std::size_t closed =
      std::count(f.curve_closed.begin(), f.curve_closed.end(), 1);
  return {f.surfaces, f.CurveCount(), closed, f.corners.size()};
}

void ExpectCounts(const Surface& s, Counts want, double angle = 30) {
  Features f = IdentifyFeatures(s, {angle});
  CheckConsistent(s, f);
  Counts got = CountsOf(f);
  EXPECT_EQ(got.surfaces, want.surfaces);
  EXPECT_EQ(got.curves, want.curves);
  EXPECT_EQ(got.closed, want.closed);
  EXPECT_EQ(got.corners, want.corners);
  Reference r = ReferenceCounts(s, angle);
  EXPECT_EQ(f.surfaces, r.surfaces);
  EXPECT_EQ(f.FeatureEdgeCount(), r.feature_edges);
  EXPECT_EQ(f.corners.size(), r.corners);
}

TEST(Features, CubeHas6Surfaces12Curves8Corners) {
  // A 3x3x3-voxel cube: each face is 18 coplanar triangles, each cube edge 3 CL
  // segments.
  Surface s = VoxelSurface(3, 3, 3, [](int, int, int) { return true; });
  ExpectCounts(s, {6, 12, 0, 8});
  Features f = IdentifyFeatures(s, {});
  EXPECT_EQ(f.FeatureEdgeCount(), 36u);
}

TEST(Features, FeatureAngleAbove90MergesCubeIntoOneSurface) {
  Surface s = VoxelSurface(2, 2, 2, [](int, int, int) { return true; });
  ExpectCounts(s, {1, 0, 0, 0}, 95);
}

TEST(Features, CylinderHas3SurfacesAnd2ClosedCurves) {
  // Side quads turn by 360/32 = 11.25 deg (< 30): one side SF; the caps meet it
  // at 90 deg. The cap rims turn by 11.25 deg at each vertex: closed curves
  // with no CV.
  Surface s = Cylinder(32, 2);
  ExpectCounts(s, {3, 2, 2, 0});
}

TEST(Features, CoarseCylinderRimsGetCorners) {
  // 8 segments: the rims turn by 45 deg (> 30) at each vertex and the side
  // quads meet at 45 deg, so this is an octagonal prism: 10 SF, 8+8 rim + 8
  // vertical curves, 16 CV.
  Surface s = Cylinder(8, 1);
  ExpectCounts(s, {10, 24, 0, 16});
}

TEST(Features, SphereHasOneSurface) {
  Surface s = UvSphere(32, 16);
  ExpectCounts(s, {1, 0, 0, 0});
}

TEST(Features, LBlock) {
  // L-shaped prism: L outline of 6 sides (one concave vertical edge) -> 6 side
  // faces + top + bottom = 8 SF; 6 top + 6 bottom + 6 vertical edges = 18
  // curves; 6 + 6 = 12 CV, each meeting exactly 3 CL.
  Surface s =
      VoxelSurface(4, 4, 2, [](int i, int j, int) { return i < 2 || j < 2; });
  ExpectCounts(s, {8, 18, 0, 12});
}

TEST(Features, BoxWithThroughHole) {
  // 6x6x2 box with a 2x2 square hole through z: 4 outer sides + 4 hole walls +
  // top + bottom (annuli) = 10 SF; outer and inner rims of top and bottom (4
  // sides each, 16)
  // + 4 outer + 4 inner vertical edges = 24 curves; 8 outer + 8 inner corners =
  // 16 CV.
  Surface s = VoxelSurface(6, 6, 2, [](int i, int j, int) {
    return !(i >= 2 && i < 4 && j >= 2 && j < 4);
  });
  ExpectCounts(s, {10, 24, 0, 16});
}

TEST(Features, OpenDiscHasOneClosedBoundaryCurve) {
  SurfaceBuilder b;
  const int n = 24;
  for (int i = 0; i < n; ++i) {
    double a0 = 2 * kPi * i / n, a1 = 2 * kPi * ((i + 1) % n) / n;
    b.Add({0, 0, 0}, {std::cos(a0), std::sin(a0), 0},
          {std::cos(a1), std::sin(a1), 0}, {0, 0, 1});
  }
  Surface s = b.Build();
  ExpectCounts(s, {1, 1, 1, 0});
}

TEST(Features, OpenSquareHas4CornersFromTurning) {
  SurfaceBuilder b;
  b.AddQuad({0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}, {0, 0, 1});
  Surface s = b.Build();
  ExpectCounts(s, {1, 4, 0, 4});
}

TEST(Features, NonManifoldEdgeIsFeatureAndCornersAtEnds) {
  // Three flaps sharing one edge (non-manifold): each flap its own SF; the
  // shared edge and the flap rims are CL; the shared edge's ends have 3 CL +
  // ... -> CV.
  SurfaceBuilder b;
  b.Add({0, 0, 0}, {1, 0, 0}, {0.5, 1, 0});
  b.Add({0, 0, 0}, {1, 0, 0}, {0.5, -1, 0});
  b.Add({0, 0, 0}, {1, 0, 0}, {0.5, 0, 1});
  Surface s = b.Build();
  Features f = IdentifyFeatures(s, {});
  CheckConsistent(s, f);
  EXPECT_EQ(f.surfaces, 3u);
  EXPECT_EQ(f.FeatureEdgeCount(), 7u);  // shared edge + 2 rim edges per flap
  EXPECT_EQ(f.corners.size(),
            5u);  // the 2 shared-edge ends (4 CL) + 3 apexes (turn)
}

TEST(Features, EmptySurface) {
  Features f = IdentifyFeatures(Surface{}, {});
  EXPECT_EQ(f.surfaces, 0u);
  EXPECT_EQ(f.CurveCount(), 0u);
  EXPECT_EQ(f.curve_offsets.size(), 1u);
}

TEST(Features, VtkHasAllCellsAndArrays) {
  Surface s = VoxelSurface(1, 1, 1, [](int, int, int) { return true; });
  Features f = IdentifyFeatures(s, {});
  std::string vtk = FeaturesVtk(s, f);
  EXPECT_NE(vtk.find("DATASET POLYDATA"), std::string::npos);
  EXPECT_NE(vtk.find("POINTS 8 double"), std::string::npos);
  EXPECT_NE(vtk.find("VERTICES 8 16"), std::string::npos);
  EXPECT_NE(vtk.find("LINES 12 36"), std::string::npos);
  EXPECT_NE(vtk.find("POLYGONS 12 48"), std::string::npos);
  EXPECT_NE(vtk.find("CELL_DATA 32"), std::string::npos);
  EXPECT_NE(vtk.find("sf 1 32 int"), std::string::npos);
  EXPECT_NE(vtk.find("curve 1 32 int"), std::string::npos);
}

// ---- public CAD models
// ------------------------------------------------------------


using testing::LoadBinaryStl;

void CheckModel(const std::string& name) {
  Surface s;
  ASSERT_TRUE(LoadBinaryStl(
      std::string(HEXMESH_SHARED_DIR) + "/corpus/public/" + name, &s))
      << name;
  ASSERT_GT(s.TriangleCount(), 0u);
  Features f = IdentifyFeatures(s, {});
  CheckConsistent(s, f);
  Reference r = ReferenceCounts(s, 30);
  EXPECT_EQ(f.surfaces, r.surfaces) << name;
  EXPECT_EQ(f.FeatureEdgeCount(), r.feature_edges) << name;
  EXPECT_EQ(f.corners.size(), r.corners) << name;
  // CL never exceed the edges with a large dihedral angle (plus open /
  // non-manifold).
  EXPECT_LE(f.FeatureEdgeCount(), r.dihedral_edges) << name;
  EXPECT_GT(f.surfaces, 1u);
  EXPECT_GT(f.CurveCount(), 0u);
  std::printf(
      "[ features ] %s: T=%zu SF=%zu curves=%zu (closed %zu) CV=%zu CL=%zu "
      "dihedral>=30: %zu\n",
      name.c_str(), s.TriangleCount(), f.surfaces, f.CurveCount(),
      static_cast<std::size_t>(
          std::count(f.curve_closed.begin(), f.curve_closed.end(), 1)),
      f.corners.size(), f.FeatureEdgeCount(), r.dihedral_edges);
}

TEST(Features, PublicModelFandisk) { CheckModel("fandisk.stl"); }
TEST(Features, PublicModelJoint) { CheckModel("joint.stl"); }
TEST(Features, PublicModelUBlock) { CheckModel("u_block.stl"); }

TEST(Features, Deterministic) {
  Surface s;
  ASSERT_TRUE(LoadBinaryStl(
      std::string(HEXMESH_SHARED_DIR) + "/corpus/public/fandisk.stl", &s));
  Features a = IdentifyFeatures(s, {}), b = IdentifyFeatures(s, {});
  EXPECT_EQ(a.surface_id, b.surface_id);
  EXPECT_EQ(a.curve_vertices, b.curve_vertices);
  EXPECT_EQ(a.corners, b.corners);
}

}  // namespace
}  // namespace hex::features
