// Tests of the refinement field (paper section 2.2): curvature sources,
// thickness samples and the thickness criterion (checked by brute force on
// uniform grids built by the grid library), sizing JSON, mixed-level marking,
// the level choice and its budget.
#include "core/field/field.h"

#include <gtest/gtest.h>

#include "common/field_model.h"
#include "common/surface_builder.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <functional>
#include <map>
#include <numeric>
#include <string>
#include <vector>

#include "core/features/features.h"
#include "core/geometry/bvh.h"
#include "core/grid/grid.h"

namespace hex::field {
namespace {

using P3 = geometry::Vec3;
using geometry::Cross;
using geometry::Dot;
using geometry::Sub;
using testing::SurfaceBuilder;
constexpr double kPi = 3.14159265358979323846;



// Axis-aligned box [lo, hi] with n x n quads per face; `cavity` orients it
// inward.
void AddBox(SurfaceBuilder* b, P3 lo, P3 hi, int n, bool cavity) {
  for (int a = 0; a < 3; ++a)
    for (int side = 0; side < 2; ++side) {
      int u = (a + 1) % 3, w = (a + 2) % 3;
      P3 out = {0, 0, 0};
      out[a] = (side ? 1 : -1) * (cavity ? -1 : 1);
      for (int i = 0; i < n; ++i)
        for (int j = 0; j < n; ++j) {
          auto at = [&](int di, int dj) {
            P3 p;
            p[a] = side ? hi[a] : lo[a];
            p[u] = lo[u] + (hi[u] - lo[u]) * (i + di) / n;
            p[w] = lo[w] + (hi[w] - lo[w]) * (j + dj) / n;
            return p;
          };
          b->Add(at(0, 0), at(1, 0), at(1, 1), out);
          b->Add(at(0, 0), at(1, 1), at(0, 1), out);
        }
    }
}

Surface BoxSurface(P3 lo, P3 hi, int n) {
  SurfaceBuilder b;
  AddBox(&b, lo, hi, n, false);
  return b.Build();
}

using testing::UvSphere;

Surface Cylinder(int n) {
  SurfaceBuilder b;
  auto ring = [&](int i, double z) {
    double a = 2 * kPi * (i % n) / n;
    return P3{std::cos(a), std::sin(a), z};
  };
  for (int i = 0; i < n; ++i) {
    b.Add({0, 0, 0}, ring(i, 0), ring(i + 1, 0), {0, 0, -1});
    b.Add({0, 0, 2}, ring(i, 2), ring(i + 1, 2), {0, 0, 1});
    P3 out = ring(i, 0);
    b.Add(ring(i, 0), ring(i + 1, 0), ring(i + 1, 2), out);
    b.Add(ring(i, 0), ring(i + 1, 2), ring(i, 2), out);
  }
  return b.Build();
}

using testing::LoadBinaryStl;

using testing::BoundsOf;

// Grid helpers written here (the field library must not need the grid library,
// and the test binary links only the field stage): same conventions as
// core/grid/grid.h.
double TestCellSize(const grid::Grid& g, int level) {
  return g.coarse_size / std::pow(3.0, level);
}

Box3 TestCellBox(const grid::Grid& g, const grid::GridCell& c) {
  double h = TestCellSize(g, c.level);
  Box3 b;
  for (int a = 0; a < 3; ++a) {
    b.min[a] = g.origin[a] + c.ijk[a] * h;
    b.max[a] = g.origin[a] + (c.ijk[a] + 1) * h;
  }
  return b;
}

// Bounding box grown to whole cells, at least half a cell of margin, centred.
grid::Grid TestCoarseGrid(const Box3& bb, double size) {
  grid::Grid g;
  g.coarse_size = size;
  for (int a = 0; a < 3; ++a) {
    g.dims[a] =
        static_cast<int>(std::ceil((bb.max[a] - bb.min[a]) / size - 1e-9)) + 1;
    g.origin[a] = 0.5 * (bb.min[a] + bb.max[a]) - 0.5 * g.dims[a] * size;
  }
  for (int k = 0; k < g.dims[2]; ++k)
    for (int j = 0; j < g.dims[1]; ++j)
      for (int i = 0; i < g.dims[0]; ++i) g.cells.push_back({{i, j, k}, 0});
  return g;
}

grid::Grid TestUniformGrid(const grid::Grid& coarse, int level) {
  grid::Grid g = coarse;
  g.cells.clear();
  int f = static_cast<int>(std::lround(std::pow(3, level)));
  for (int k = 0; k < coarse.dims[2] * f; ++k)
    for (int j = 0; j < coarse.dims[1] * f; ++j)
      for (int i = 0; i < coarse.dims[0] * f; ++i)
        g.cells.push_back({{i, j, k}, static_cast<uint8_t>(level)});
  return g;
}

double TestUniformCellCount(const grid::Grid& coarse, int level) {
  return static_cast<double>(coarse.dims[0]) * coarse.dims[1] * coarse.dims[2] *
         std::pow(27.0, level);
}

// Everything a field test needs, built from one surface.
using Model = testing::FieldModel;

// Brute force on a uniform grid built by the grid library: straddling cells
// (box overlaps the surface) lacking a vertex-adjacent interior cell (no
// overlap, centre inside).
std::size_t ThinCellsBruteForce(const grid::Grid& g, const geometry::Bvh& bvh,
                                std::size_t* straddling) {
  const int L = g.cells.empty() ? 0 : g.cells[0].level;
  const int f = static_cast<int>(std::lround(std::pow(3, L)));
  const int nx = g.dims[0] * f, ny = g.dims[1] * f, nz = g.dims[2] * f;
  std::vector<int64_t> at(static_cast<std::size_t>(nx) * ny * nz, -1);
  auto lin = [&](int i, int j, int k) {
    return i + static_cast<int64_t>(nx) * (j + static_cast<int64_t>(ny) * k);
  };
  for (std::size_t c = 0; c < g.cells.size(); ++c)
    at[lin(g.cells[c].ijk[0], g.cells[c].ijk[1], g.cells[c].ijk[2])] = c;
  EXPECT_EQ(g.cells.size(), at.size());
  std::vector<uint8_t> strad(g.cells.size());
  for (std::size_t c = 0; c < g.cells.size(); ++c)
    strad[c] = bvh.BoxOverlapsAny(TestCellBox(g, g.cells[c]));
  std::size_t thin = 0;
  *straddling = 0;
  for (std::size_t c = 0; c < g.cells.size(); ++c) {
    if (!strad[c]) continue;
    ++*straddling;
    bool ok = false;
    for (int d = 0; d < 27 && !ok; ++d) {
      int qi = g.cells[c].ijk[0] + d % 3 - 1,
          qj = g.cells[c].ijk[1] + (d / 3) % 3 - 1,
          qk = g.cells[c].ijk[2] + d / 9 - 1;
      if (d == 13 || qi < 0 || qj < 0 || qk < 0 || qi >= nx || qj >= ny ||
          qk >= nz)
        continue;
      int64_t q = at[lin(qi, qj, qk)];
      if (q < 0 || strad[q]) continue;
      Box3 b = TestCellBox(g, g.cells[q]);
      ok = bvh.Inside({(b.min[0] + b.max[0]) / 2, (b.min[1] + b.max[1]) / 2,
                       (b.min[2] + b.max[2]) / 2});
    }
    thin += !ok;
  }
  return thin;
}

// ---- sizing JSON
// ---------------------------------------------------------------------

TEST(Sizing, ParsesAllKinds) {
  SizingSpec sz;
  std::string msg;
  ASSERT_EQ(ParseSizing(R"({"global": 0.5, "surfaces": [{"id": 3, "size": 0.1}],
      "curves": [{"id": 2, "size": 5e-2}], "boxes": [{"min": [0,0,0], "max": [1,2,3], "size": 0.2}]})",
                        &sz, &msg),
            Status::kOk)
      << msg;
  EXPECT_EQ(sz.global, 0.5);
  ASSERT_EQ(sz.surfaces.size(), 1u);
  EXPECT_EQ(sz.surfaces[0].id, 3u);
  EXPECT_EQ(sz.surfaces[0].size, 0.1);
  ASSERT_EQ(sz.curves.size(), 1u);
  EXPECT_EQ(sz.curves[0].size, 0.05);
  ASSERT_EQ(sz.boxes.size(), 1u);
  EXPECT_EQ(sz.boxes[0].box.max[2], 3.0);
  EXPECT_EQ(ParseSizing("  \n", &sz, &msg), Status::kOk);
  EXPECT_TRUE(sz.Empty());
}

TEST(Sizing, SyntaxErrorNamesPosition) {
  SizingSpec sz;
  std::string msg;
  EXPECT_EQ(ParseSizing("{\"global\": 0.5,\n \"surfaces\" [1]}", &sz, &msg),
            Status::kInvalidOption);
  EXPECT_NE(msg.find("expected ':'"), std::string::npos) << msg;
  EXPECT_NE(msg.find("at byte 28 (line 2, column 13)"), std::string::npos)
      << msg;
  EXPECT_EQ(ParseSizing("{\"global\": 0.5", &sz, &msg), Status::kInvalidOption);
  EXPECT_NE(msg.find("byte 14"), std::string::npos) << msg;
  EXPECT_EQ(ParseSizing("{\"global\": 01}", &sz, &msg), Status::kInvalidOption);
  EXPECT_EQ(ParseSizing("[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[["
                        "[[[[[[[[[[[[[[[[[]]",
                        &sz, &msg),
            Status::kInvalidOption);
  EXPECT_NE(msg.find("nesting"), std::string::npos) << msg;
}

TEST(Sizing, SchemaErrors) {
  SizingSpec sz;
  std::string msg;
  EXPECT_EQ(ParseSizing(R"({"globl": 1})", &sz, &msg), Status::kInvalidOption);
  EXPECT_NE(msg.find("unknown key \"globl\""), std::string::npos) << msg;
  EXPECT_NE(msg.find("byte 1"), std::string::npos) << msg;
  EXPECT_EQ(ParseSizing(R"({"global": -1})", &sz, &msg),
            Status::kInvalidOption);
  EXPECT_NE(msg.find("> 0"), std::string::npos) << msg;
  EXPECT_EQ(ParseSizing(R"({"surfaces": [{"id": 1.5, "size": 1}]})", &sz, &msg),
            Status::kInvalidOption);
  EXPECT_EQ(ParseSizing(R"({"surfaces": [{"size": 1}]})", &sz, &msg),
            Status::kInvalidOption);
  EXPECT_NE(msg.find("missing key \"id\""), std::string::npos) << msg;
  EXPECT_EQ(
      ParseSizing(R"({"boxes": [{"min": [1,0,0], "max": [0,1,1], "size": 1}]})",
                  &sz, &msg),
      Status::kInvalidOption);
  EXPECT_EQ(
      ParseSizing(R"({"boxes": [{"min": [0,0], "max": [1,1,1], "size": 1}]})",
                  &sz, &msg),
      Status::kInvalidOption);
  EXPECT_EQ(ParseSizing("[1, 2]", &sz, &msg), Status::kInvalidOption);
}

TEST(Field, BadSizingJsonIsInvalidOption) {
  Surface s = BoxSurface({0, 0, 0}, {1, 1, 1}, 1);
  features::Features f = features::IdentifyFeatures(s, {});
  geometry::Bvh bvh(s);
  FieldOptions o;
  o.sizing_json = "{\"global\": }";
  FieldResult r = BuildRefinementField(s, f, bvh, o);
  EXPECT_EQ(r.status, Status::kInvalidOption);
  EXPECT_NE(r.message.find("byte 11"), std::string::npos) << r.message;
  o.sizing_json = R"({"surfaces": [{"id": 99, "size": 1}]})";
  r = BuildRefinementField(s, f, bvh, o);
  EXPECT_EQ(r.status, Status::kOk);
  ASSERT_EQ(r.warnings.size(), 1u);
  EXPECT_EQ(r.warnings[0].code, "sizing_unknown_id");
}

// ---- curvature sources
// ------------------------------------------------------------------

TEST(Field, CurvatureSourcesFollowThePaper) {
  // Cube: every non-CL edge is flat -> no source.
  EXPECT_EQ(
      testing::MakeFieldModel(BoxSurface({0, 0, 0}, {1, 1, 1}, 3)).field.source_points.size(),
      0u);
  // Sphere: no CL; every vertex has a curved edge -> one source per vertex.
  // Brute force: vertices on an edge whose two triangles' normals differ by > 5
  // deg. The poles' fan edges turn by ~1 deg only, so the poles get none.
  Model sphere = testing::MakeFieldModel(UvSphere(32, 16));
  std::map<std::pair<uint32_t, uint32_t>, std::vector<uint32_t>> edges;
  const Surface& ss = sphere.s;
  for (uint32_t t = 0; t < ss.TriangleCount(); ++t)
    for (int k = 0; k < 3; ++k) {
      uint32_t a = ss.triangles[3 * t + k],
               b = ss.triangles[3 * t + (k + 1) % 3];
      edges[{std::min(a, b), std::max(a, b)}].push_back(t);
    }
  auto normal = [&](uint32_t t) {
    auto p = [&](int k) {
      const double* q = &ss.positions[3 * ss.triangles[3 * t + k]];
      return P3{q[0], q[1], q[2]};
    };
    P3 n = Cross(Sub(p(1), p(0)), Sub(p(2), p(0)));
    double l = std::sqrt(Dot(n, n));
    return P3{n[0] / l, n[1] / l, n[2] / l};
  };
  std::vector<int> has(ss.VertexCount(), 0);
  for (const auto& [e, ts] : edges)
    if (ts.size() == 2 &&
        Dot(normal(ts[0]), normal(ts[1])) < std::cos(5 * kPi / 180))
      has[e.first] = has[e.second] = 1;
  std::size_t want = std::count(has.begin(), has.end(), 1);
  EXPECT_EQ(sphere.field.source_points.size(), 3 * want);
  EXPECT_EQ(want, ss.VertexCount() - 2);
  // Cylinder: side edges (11.25 deg) have both ends on the rims (CL): sources
  // along the vertical edge, round(2 / chord) each; the side diagonal is flat.
  Model cyl = testing::MakeFieldModel(Cylinder(32));
  double chord = 2 * std::sin(kPi / 32);
  long per_edge = std::lround(2 / chord);
  EXPECT_EQ(cyl.field.source_points.size(), 3u * 32 * per_edge);
  // eps above every dihedral: nothing.
  FieldOptions o;
  o.curvature_angle_deg = 20;
  EXPECT_EQ(testing::MakeFieldModel(UvSphere(32, 16), o).field.source_points.size(), 0u);
}

TEST(Field, CurvatureMarksCellsWithTwoSources) {
  Model m = testing::MakeFieldModel(UvSphere(32, 16));
  grid::Grid coarse = TestCoarseGrid(BoundsOf(m.s), 0.5);
  FieldOptions o;
  o.min_layers = 1;  // curvature only
  MarkResult r = MarkCells(m.field, coarse, m.bvh, o);
  // Brute force: count sources per cell.
  std::vector<int> count(coarse.cells.size(), 0);
  for (std::size_t i = 0; i < m.field.source_points.size(); i += 3)
    for (std::size_t c = 0; c < coarse.cells.size(); ++c) {
      Box3 b = TestCellBox(coarse, coarse.cells[c]);
      const double* p = &m.field.source_points[i];
      bool in = true;
      for (int a = 0; a < 3; ++a)
        in = in && p[a] >= b.min[a] && p[a] < b.max[a];
      if (in) {
        ++count[c];
        break;
      }
    }
  std::vector<uint32_t> want;
  for (uint32_t c = 0; c < count.size(); ++c)
    if (count[c] > 1) want.push_back(c);
  EXPECT_EQ(r.cells, want);
  EXPECT_EQ(r.curvature, want.size());
  EXPECT_GT(want.size(), 0u);
  EXPECT_EQ(r.thickness, 0u);
  o.max_level = 0;  // cells at max_level are never marked
  EXPECT_TRUE(MarkCells(m.field, coarse, m.bvh, o).cells.empty());
}

// ---- thickness
// -------------------------------------------------------------------------

TEST(Field, ThicknessOfAPlate) {
  Model m = testing::MakeFieldModel(BoxSurface({0, 0, 0}, {10, 10, 0.3}, 4));
  ASSERT_FALSE(m.field.sample_thickness.empty());
  EXPECT_NEAR(m.field.thickness_min, 0.3, 1e-6);
  EXPECT_NEAR(m.field.thickness_estimate, 0.3, 1e-6);
  // Samples are spread by area over every triangle: the side faces' samples
  // measure 10 (across the plate), the others 0.3; the weights add up to the
  // surface area.
  const auto& sp = m.field.sample_points;
  std::size_t side = 0, wrong = 0;
  double area = 0;
  for (std::size_t k = 0; k < m.field.sample_thickness.size(); ++k) {
    double x = sp[3 * k], y = sp[3 * k + 1];
    bool on_side = std::fabs(x) < 1e-9 || std::fabs(x - 10) < 1e-9 ||
                   std::fabs(y) < 1e-9 || std::fabs(y - 10) < 1e-9;
    side += on_side;
    wrong += std::fabs(m.field.sample_thickness[k] - (on_side ? 10 : 0.3)) > 1e-4;
    area += m.field.sample_area[k];
  }
  EXPECT_EQ(wrong, 0u);
  EXPECT_GT(side, 4u * 4 * 2 * 4);  // more than one per side triangle
  EXPECT_NEAR(area, 2 * 100 + 4 * 10 * 0.3, 1e-3);
  EXPECT_GT(m.field.sample_thickness.size(), FieldOptions{}.max_thickness_samples / 2);
}

TEST(Field, ThinPlateMarkedUntilThreeLayersFit) {
  Model m = testing::MakeFieldModel(BoxSurface({0.05, 0.05, 0.05}, {3.05, 3.05, 0.45}, 3));
  grid::Grid coarse = TestCoarseGrid(BoundsOf(m.s), 1.0);
  FieldOptions o;
  o.max_level = 3;
  for (int level = 0; level <= 2; ++level) {
    grid::Grid g = TestUniformGrid(coarse, level);
    MarkResult r = MarkCells(m.field, g, m.bvh, o);
    std::size_t straddling = 0;
    std::size_t thin = ThinCellsBruteForce(g, m.bvh, &straddling);
    EXPECT_EQ(r.thickness, thin) << "level " << level;
    EXPECT_EQ(r.straddling, straddling) << "level " << level;
    if (level < 2) {
      EXPECT_GT(thin, 0u) << "0.4 thick plate, cell " << TestCellSize(g, level);
    }
  }
  LevelChoice lc = ChooseUniformLevel(m.field, coarse, m.bvh, o);
  EXPECT_TRUE(lc.warnings.empty());
  EXPECT_EQ(lc.thickness, 0u);
  std::size_t straddling = 0;
  EXPECT_EQ(ThinCellsBruteForce(TestUniformGrid(coarse, lc.level), m.bvh,
                                &straddling),
            0u);
  EXPECT_GT(ThinCellsBruteForce(TestUniformGrid(coarse, lc.level - 1), m.bvh,
                                &straddling),
            0u);
}

TEST(Field, HollowBoxStrictThicknessHoldsAtChosenLevel) {
  // A closed box with a cavity (second, inward shell): walls 0.4 thick.
  SurfaceBuilder b;
  AddBox(&b, {0, 0, 0}, {4, 4, 4}, 4, false);
  AddBox(&b, {0.4, 0.4, 0.4}, {3.6, 3.6, 3.6}, 4, true);
  Model m = testing::MakeFieldModel(b.Build());
  EXPECT_NEAR(m.field.thickness_estimate, 0.4, 1e-5);
  grid::Grid coarse = TestCoarseGrid(BoundsOf(m.s), 1.0);
  FieldOptions o;
  o.strict_thickness = true;
  o.max_level = 3;
  LevelChoice lc = ChooseUniformLevel(m.field, coarse, m.bvh, o);
  EXPECT_TRUE(lc.warnings.empty());
  std::size_t straddling = 0;
  EXPECT_EQ(ThinCellsBruteForce(TestUniformGrid(coarse, lc.level), m.bvh,
                                &straddling),
            0u);
  ASSERT_GT(lc.level, 0);
  EXPECT_GT(ThinCellsBruteForce(TestUniformGrid(coarse, lc.level - 1), m.bvh,
                                &straddling),
            0u);
}

// The thin-walled public models. Their thinnest parts (blade edges of fan,
// 0.24-thick slivers of the 212-long scad_example019) are thinner than any
// uniform cell within the 5M budget, so "no straddling cell without an interior
// neighbour" cannot hold everywhere; what is checked: the marking equals a
// brute-force evaluation at every level, the share of such cells shrinks with
// each level, and the chosen level is the smallest whose brute-force ratio is
// below alpha (or carries a truthful cap warning).
void CheckThinWalled(const std::string& name, double coarse_fraction,
                     int max_level) {
  Surface s;
  ASSERT_TRUE(LoadBinaryStl(
      std::string(HEXMESH_SHARED_DIR) + "/corpus/public/" + name, &s));
  FieldOptions o;
  o.curvature_angle_deg =
      179;  // thickness only, so the level is the thickness's
  o.max_level = max_level;
  auto t0 = std::chrono::steady_clock::now();
  Model m = testing::MakeFieldModel(std::move(s), o);
  Box3 bb = BoundsOf(m.s);
  double longest = std::max(
      {bb.max[0] - bb.min[0], bb.max[1] - bb.min[1], bb.max[2] - bb.min[2]});
  grid::Grid coarse = TestCoarseGrid(bb, longest * coarse_fraction);
  LevelChoice lc = ChooseUniformLevel(m.field, coarse, m.bvh, o);
  double secs =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0)
          .count();
  FieldOptions every = o;
  every.max_level = 99;  // evaluate the criterion at the last level too
  std::vector<double> thin_share, ratio;
  for (int level = 0; level <= lc.level; ++level) {
    grid::Grid g = TestUniformGrid(coarse, level);
    std::size_t straddling = 0;
    std::size_t thin = ThinCellsBruteForce(g, m.bvh, &straddling);
    MarkResult r = MarkCells(m.field, g, m.bvh, every);
    // Once the cells resolve the walls, cells next to acute CLs are exempt (field.h), so
    // the marking may only find fewer than the brute force there.
    if (TestCellSize(g, level) * o.min_layers > m.field.thickness_estimate) {
      EXPECT_EQ(r.thickness, thin) << name << " level " << level;
    } else {
      EXPECT_LE(r.thickness, thin) << name << " level " << level;
    }
    EXPECT_EQ(r.straddling, straddling) << name << " level " << level;
    thin_share.push_back(static_cast<double>(thin) / straddling);
    ratio.push_back(static_cast<double>(r.thickness) / g.cells.size());
    std::printf(
        "[ field ] %s level %d: %zu cells, %zu straddling, %zu without "
        "interior neighbour\n",
        name.c_str(), level, g.cells.size(), straddling, thin);
    if (level > 0) {
      EXPECT_LE(thin_share[level], thin_share[level - 1])
          << name << " level " << level;
    }
  }
  EXPECT_LT(thin_share.back(), 0.1) << name;
  if (lc.warnings.empty()) {
    EXPECT_LT(ratio[lc.level], o.alpha);
  } else {
    EXPECT_GE(ratio[lc.level], o.alpha);
    EXPECT_TRUE(lc.warnings[0].code == "max_level" ||
                lc.warnings[0].code == "max_cells");
  }
  ASSERT_GT(lc.level, 0) << "thin walls must need refinement";
  EXPECT_GE(ratio[lc.level - 1], o.alpha);
  EXPECT_DOUBLE_EQ(lc.ratio, ratio[lc.level]);
  std::printf(
      "[ field ] %s: thickness min %.4g est %.4g, coarse %.4g, level %d%s%s, "
      "%.2f s\n",
      name.c_str(), m.field.thickness_min, m.field.thickness_estimate,
      coarse.coarse_size, lc.level, lc.warnings.empty() ? "" : ", warning: ",
      lc.warnings.empty() ? "" : lc.warnings[0].message.c_str(), secs);
}

TEST(Field, ThinWalledScadExample019) {
  CheckThinWalled("scad_example019.stl", 1.0 / 8, 3);
}
TEST(Field, ThinWalledFan) { CheckThinWalled("fan.stl", 1.0 / 5, 3); }

// ---- mixed levels, sizing, budget, dump
// ------------------------------------------------------

// Coarse grid where cells chosen by `split` are replaced by their 27 children,
// recursively down to level 2.
void SplitInto(const grid::GridCell& c,
               const std::function<bool(const grid::GridCell&)>& split,
               std::vector<grid::GridCell>* out) {
  if (c.level >= 2 || !split(c)) {
    out->push_back(c);
    return;
  }
  for (int d = 0; d < 27; ++d)
    SplitInto({{3 * c.ijk[0] + d % 3, 3 * c.ijk[1] + (d / 3) % 3,
                3 * c.ijk[2] + d / 9},
               static_cast<uint8_t>(c.level + 1)},
              split, out);
}

grid::Grid MixedGrid(const grid::Grid& coarse,
                     const std::function<bool(const grid::GridCell&)>& split) {
  grid::Grid g = coarse;
  g.cells.clear();
  for (const grid::GridCell& c : coarse.cells) SplitInto(c, split, &g.cells);
  return g;
}

bool Touch(const Box3& a, const Box3& b) {
  for (int c = 0; c < 3; ++c)
    if (a.min[c] > b.max[c] + 1e-12 || b.min[c] > a.max[c] + 1e-12)
      return false;
  return true;
}

TEST(Field, MixedLevelThicknessMatchesBruteForce) {
  // 0.4 thick plate: only level-2 cells (1/9) leave room for interior cells.
  Model m = testing::MakeFieldModel(BoxSurface({0.05, 0.05, 0.05}, {3.05, 3.05, 0.45}, 3));
  grid::Grid coarse = TestCoarseGrid(BoundsOf(m.s), 1.0);
  grid::Grid g = MixedGrid(coarse, [](const grid::GridCell& c) {
    return c.level == 0 ? c.ijk[0] == 1 && c.ijk[1] == 1 : c.ijk[0] % 3 != 1;
  });
  std::size_t by_level[3] = {0, 0, 0};
  for (const auto& c : g.cells) ++by_level[c.level];
  ASSERT_GT(by_level[0] * by_level[1] * by_level[2], 0u);
  FieldOptions o;
  o.max_level = 3;
  MarkResult r = MarkCells(m.field, g, m.bvh, o);
  std::vector<uint8_t> strad(g.cells.size()), interior(g.cells.size());
  for (std::size_t c = 0; c < g.cells.size(); ++c) {
    Box3 b = TestCellBox(g, g.cells[c]);
    strad[c] = m.bvh.BoxOverlapsAny(b);
    interior[c] = !strad[c] && m.bvh.Inside({(b.min[0] + b.max[0]) / 2,
                                             (b.min[1] + b.max[1]) / 2,
                                             (b.min[2] + b.max[2]) / 2});
  }
  // Brute force: the 26 same-size neighbour boxes of each straddling cell,
  // whatever leaves cover them.
  auto interior_box = [&](const Box3& b) {
    return !m.bvh.BoxOverlapsAny(b) &&
           m.bvh.Inside({(b.min[0] + b.max[0]) / 2, (b.min[1] + b.max[1]) / 2,
                         (b.min[2] + b.max[2]) / 2});
  };
  Box3 domain = TestCellBox(coarse, coarse.cells.front());
  for (const auto& c : coarse.cells) {
    Box3 b = TestCellBox(coarse, c);
    for (int a = 0; a < 3; ++a) {
      domain.min[a] = std::min(domain.min[a], b.min[a]);
      domain.max[a] = std::max(domain.max[a], b.max[a]);
    }
  }
  std::vector<uint32_t> want;
  std::size_t differs_from_leaf_rule = 0;
  // Cells within two of their own size of an acute CL are exempt: brute force over the
  // segments (sampled finely). A box has no acute edge, so none is exempt here.
  auto near_crease = [&](const Box3& cb, double h) {
    const std::vector<double>& sg = m.field.curve_segments;
    for (std::size_t e = 0; 6 * e + 5 < sg.size(); ++e)
      for (int t = 0; t <= 200 && m.field.segment_acute[e]; ++t) {
        double u = t / 200.0, q[3];
        bool in = true;
        for (int a = 0; a < 3; ++a) {
          q[a] = sg[6 * e + a] + u * (sg[6 * e + 3 + a] - sg[6 * e + a]);
          in = in && q[a] >= cb.min[a] - 2 * h - 1e-12 && q[a] <= cb.max[a] + 2 * h + 1e-12;
        }
        if (in) return true;
      }
    return false;
  };
  std::size_t exempt = 0;
  for (uint32_t c = 0; c < g.cells.size(); ++c) {
    if (!strad[c]) continue;
    Box3 cb = TestCellBox(g, g.cells[c]);
    double h = cb.max[0] - cb.min[0];
    if (near_crease(cb, h)) {
      ++exempt;
      continue;
    }
    bool ok = false;
    for (int d = 0; d < 27 && !ok; ++d) {
      if (d == 13) continue;
      Box3 nb = cb;
      int off[3] = {d % 3 - 1, (d / 3) % 3 - 1, d / 9 - 1};
      bool in_domain = true;
      for (int a = 0; a < 3; ++a) {
        nb.min[a] += off[a] * h;
        nb.max[a] += off[a] * h;
        in_domain = in_domain && nb.min[a] >= domain.min[a] - 1e-9 &&
                    nb.max[a] <= domain.max[a] + 1e-9;
      }
      ok = in_domain && interior_box(nb);
    }
    // The rule judged by touching leaves instead, to show the cases differ.
    bool leaf_ok = false;
    for (uint32_t d = 0; d < g.cells.size() && !leaf_ok; ++d)
      leaf_ok = d != c && interior[d] && Touch(cb, TestCellBox(g, g.cells[d]));
    differs_from_leaf_rule += leaf_ok != ok;
    if (!ok) want.push_back(c);
  }
  EXPECT_GT(differs_from_leaf_rule, 0u) << "the grid should exercise both rules";
  EXPECT_EQ(exempt, 0u);
  EXPECT_EQ(r.cells, want);
  EXPECT_EQ(r.thickness, want.size());
  EXPECT_GT(want.size(), 0u);
  EXPECT_LT(want.size(), static_cast<std::size_t>(
                             std::count(strad.begin(), strad.end(), 1)));
  // A shuffled cell list (lattice mode) marks the same cells.
  grid::Grid u = TestUniformGrid(coarse, 1), shuffled = u;
  std::reverse(shuffled.cells.begin(), shuffled.cells.end());
  MarkResult ru = MarkCells(m.field, u, m.bvh, o),
             rs = MarkCells(m.field, shuffled, m.bvh, o);
  ASSERT_EQ(ru.cells.size(), rs.cells.size());
  for (std::size_t i = 0; i < ru.cells.size(); ++i)
    EXPECT_EQ(rs.cells[rs.cells.size() - 1 - i],
              u.cells.size() - 1 - ru.cells[i]);
}

TEST(Field, SizingMarksWhereAsked) {
  FieldOptions o;
  o.min_layers = 1;
  o.max_level = 3;
  Surface s = BoxSurface({0.1, 0.1, 0.1}, {2.9, 2.9, 2.9}, 2);
  features::Features f = features::IdentifyFeatures(s, {});
  geometry::Bvh bvh(s);
  grid::Grid g =
      TestUniformGrid(TestCoarseGrid(BoundsOf(s), 1.0), 1);  // cells of 1/3
  auto run = [&](const std::string& json) {
    o.sizing_json = json;
    FieldResult fr = BuildRefinementField(s, f, bvh, o);
    EXPECT_EQ(fr.status, Status::kOk) << fr.message;
    return MarkCells(fr.field, g, bvh, o);
  };
  EXPECT_EQ(run(R"({"global": 0.5})").sizing, 0u);
  EXPECT_EQ(run(R"({"global": 0.2})").sizing, g.cells.size());
  // A box region: exactly the cells whose closed box overlaps it.
  MarkResult rb = run(
      R"({"boxes": [{"min": [1.2, 1.2, 1.2], "max": [1.4, 1.4, 1.4], "size": 0.1}]})");
  std::size_t want = 0;
  for (const auto& c : g.cells)
    want += Touch(TestCellBox(g, c), Box3{{1.2, 1.2, 1.2}, {1.4, 1.4, 1.4}});
  EXPECT_EQ(rb.sizing, want);
  EXPECT_GT(want, 0u);
  // One SF: exactly the cells overlapping one of its triangles.
  uint32_t sf = f.surface_id[0];
  MarkResult rs = run("{\"surfaces\": [{\"id\": " + std::to_string(sf) +
                      ", \"size\": 0.1}]}");
  std::vector<uint32_t> cells;
  for (uint32_t c = 0; c < g.cells.size(); ++c)
    for (uint32_t t : bvh.BoxTriangles(TestCellBox(g, g.cells[c])))
      if (f.surface_id[t] == sf) {
        cells.push_back(c);
        break;
      }
  EXPECT_EQ(rs.cells, cells);
  EXPECT_GT(cells.size(), 0u);
  // One curve: exactly the cells its segments cross (a cube edge: a line of
  // cells).
  MarkResult rc = run(R"({"curves": [{"id": 0, "size": 0.1}]})");
  EXPECT_GT(rc.sizing, 0u);
  EXPECT_LT(rc.sizing, rs.sizing);
  // ChooseUniformLevel honours the global size: cells of 1/9 <= 0.2 < 1/3.
  o.sizing_json = R"({"global": 0.2})";
  FieldResult fr = BuildRefinementField(s, f, bvh, o);
  EXPECT_EQ(
      ChooseUniformLevel(fr.field, TestCoarseGrid(BoundsOf(s), 1.0), bvh, o)
          .level,
      2);
}

TEST(Field, CellBudgetCapsTheLevelWithWarning) {
  Model m = testing::MakeFieldModel(BoxSurface({0.05, 0.05, 0.05}, {3.05, 3.05, 0.15}, 3));
  grid::Grid coarse = TestCoarseGrid(BoundsOf(m.s), 1.0);
  FieldOptions o;
  o.max_level = 4;
  o.max_cells = TestUniformCellCount(coarse, 1) + 1;
  LevelChoice lc = ChooseUniformLevel(m.field, coarse, m.bvh, o);
  EXPECT_EQ(lc.level, 1);
  ASSERT_FALSE(lc.warnings.empty());
  EXPECT_EQ(lc.warnings[0].code, "max_cells");
  o.max_cells = 5e6;
  o.max_level = 1;
  lc = ChooseUniformLevel(m.field, coarse, m.bvh, o);
  ASSERT_FALSE(lc.warnings.empty());
  EXPECT_EQ(lc.warnings[0].code, "max_level");
}

TEST(Field, TargetLevelsAndVtk) {
  Model m = testing::MakeFieldModel(BoxSurface({0.05, 0.05, 0.05}, {3.05, 3.05, 0.45}, 3));
  grid::Grid coarse = TestCoarseGrid(BoundsOf(m.s), 1.0);
  std::vector<int> t = TargetLevels(m.field, coarse);
  ASSERT_EQ(t.size(), coarse.cells.size());
  // 0.4 thick / 3 layers -> cells of 1/9: level 2 in the cells holding a
  // sample of the top or bottom face; the side faces measure 3 across (level
  // 0), and so do cells without samples.
  EXPECT_EQ(*std::max_element(t.begin(), t.end()), 2);
  std::vector<int> want(coarse.cells.size(), 0);
  for (std::size_t k = 0; k < m.field.sample_thickness.size(); ++k) {
    const double* q = &m.field.sample_points[3 * k];
    if (m.field.sample_thickness[k] > 0.5) continue;
    for (std::size_t c = 0; c < coarse.cells.size(); ++c) {
      Box3 b = TestCellBox(coarse, coarse.cells[c]);
      bool in = true;
      for (int a = 0; a < 3; ++a) in = in && q[a] >= b.min[a] && q[a] < b.max[a];
      if (in) want[c] = 2;
    }
  }
  EXPECT_EQ(t, want);
  std::string vtk = FieldVtk(m.field, &coarse);
  EXPECT_NE(vtk.find("DATASET POLYDATA"), std::string::npos);
  EXPECT_NE(vtk.find("target_level 1 "), std::string::npos);
  char head[64];
  std::snprintf(head, sizeof head, "POLYGONS %zu", 6 * coarse.cells.size());
  EXPECT_NE(vtk.find(head), std::string::npos);
  EXPECT_NE(FieldVtk(m.field, nullptr).find("POLYGONS 0 0"), std::string::npos);
}

TEST(Field, InvalidOptions) {
  Surface s = BoxSurface({0, 0, 0}, {1, 1, 1}, 1);
  features::Features f = features::IdentifyFeatures(s, {});
  geometry::Bvh bvh(s);
  FieldOptions o;
  o.min_layers = 0;
  EXPECT_EQ(BuildRefinementField(s, f, bvh, o).status, Status::kInvalidOption);
  o = {};
  o.curvature_angle_deg = -1;
  EXPECT_EQ(BuildRefinementField(s, f, bvh, o).status, Status::kInvalidOption);
}

TEST(Field, ProgressIsReportedAndCancels) {
  Surface s = UvSphere(200, 100);  // 40k triangles: several thickness checkpoints
  features::Features f = features::IdentifyFeatures(s, {});
  geometry::Bvh bvh(s);
  FieldOptions o;
  std::vector<double> seen;
  FieldResult full = BuildRefinementField(s, f, bvh, o, [&](double x) {
    seen.push_back(x);
    return true;
  });
  ASSERT_EQ(full.status, Status::kOk);
  ASSERT_GE(seen.size(), 2u);
  EXPECT_TRUE(std::is_sorted(seen.begin(), seen.end()));
  EXPECT_GE(seen.front(), 0.0);
  EXPECT_LE(seen.back(), 1.0);
  FieldResult stopped = BuildRefinementField(s, f, bvh, o, [](double) { return false; });
  EXPECT_EQ(stopped.status, Status::kCancelled);
  EXPECT_FALSE(stopped.message.empty());
  grid::Grid coarse = TestCoarseGrid(BoundsOf(s), 0.5);
  LevelChoice lc = ChooseUniformLevel(full.field, coarse, bvh, o, [](double) { return false; });
  EXPECT_EQ(lc.status, Status::kCancelled);
  MarkResult m = MarkCells(full.field, TestUniformGrid(coarse, 1), bvh, o,
                           [](double) { return false; });
  EXPECT_EQ(m.status, Status::kCancelled);
  EXPECT_TRUE(m.cells.empty());
}

}  // namespace
}  // namespace hex::field
