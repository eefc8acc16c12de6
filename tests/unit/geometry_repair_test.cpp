// Tests for core/geometry/surface_repair: welding, degenerate and duplicate
// removal, adjacency, shells, orientation (with a randomised property test)
// and the bad corpus. No timings here: tools/bench_stl.cpp measures the repair time.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <map>
#include <random>
#include <string>
#include <vector>

#include "core/geometry/surface_repair.h"
#include "core/io/stl.h"

namespace hex::geometry {
namespace {

using Tri = std::array<float, 9>;

const std::string kShared = HEXMESH_SHARED_DIR;

TriangleSoup ToSoup(const std::vector<Tri>& tris) {
  TriangleSoup s;
  for (const Tri& t : tris)
    s.corners.insert(s.corners.end(), t.begin(), t.end());
  return s;
}

/** Closed cube [c-h, c+h]^3, n x n quads per face, outward (counter-clockwise
 * from outside). */
std::vector<Tri> Cube(int n, std::array<float, 3> c = {0, 0, 0}, float h = 1) {
  auto coord = [&](int axis, int i) {
    return c[axis] +
           h * (2.0f * static_cast<float>(i) / static_cast<float>(n) - 1.0f);
  };
  std::vector<Tri> out;
  for (int axis = 0; axis < 3; ++axis) {
    for (int side = 0; side < 2; ++side) {
      int u = (axis + 1) % 3, v = (axis + 2) % 3;  // u x v = +axis
      if (side == 0) std::swap(u, v);
      auto corner = [&](int i, int j, float* p) {
        p[axis] = coord(axis, side * n);
        p[u] = coord(u, i);
        p[v] = coord(v, j);
      };
      for (int i = 0; i < n; ++i) {
        for (int j = 0; j < n; ++j) {
          Tri a, b;
          corner(i, j, &a[0]), corner(i + 1, j, &a[3]),
              corner(i + 1, j + 1, &a[6]);
          corner(i, j, &b[0]), corner(i + 1, j + 1, &b[3]),
              corner(i, j + 1, &b[6]);
          out.push_back(a), out.push_back(b);
        }
      }
    }
  }
  return out;
}

Tri Flipped(Tri t) {
  for (int d = 0; d < 3; ++d) std::swap(t[3 + d], t[6 + d]);
  return t;
}

std::vector<Tri> Concat(std::vector<Tri> a, const std::vector<Tri>& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

bool HasWarning(const RepairResult& r, const std::string& code) {
  for (const Warning& w : r.warnings) {
    if (w.code == code) return true;
  }
  return false;
}

std::string WarningText(const RepairResult& r, const std::string& code) {
  for (const Warning& w : r.warnings) {
    if (w.code == code) return w.message;
  }
  return "";
}

/** Directed edge counts computed independently of the repair's adjacency. */
std::map<std::pair<uint32_t, uint32_t>, int> DirectedEdges(const Surface& s) {
  std::map<std::pair<uint32_t, uint32_t>, int> e;
  for (std::size_t t = 0; t < s.TriangleCount(); ++t) {
    for (int k = 0; k < 3; ++k)
      ++e[{s.triangles[3 * t + k], s.triangles[3 * t + (k + 1) % 3]}];
  }
  return e;
}

/** Closed and consistently oriented: each edge used once in each direction. */
bool ClosedAndConsistent(const Surface& s) {
  const auto e = DirectedEdges(s);
  for (const auto& [edge, n] : e) {
    if (n != 1) return false;
    auto it = e.find({edge.second, edge.first});
    if (it == e.end() || it->second != 1) return false;
  }
  return true;
}

double Volume(const Surface& s) {
  double v = 0;
  for (std::size_t t = 0; t < s.TriangleCount(); ++t) {
    const double* a = &s.positions[3 * s.triangles[3 * t]];
    const double* b = &s.positions[3 * s.triangles[3 * t + 1]];
    const double* c = &s.positions[3 * s.triangles[3 * t + 2]];
    v += (a[0] * (b[1] * c[2] - b[2] * c[1]) -
          a[1] * (b[0] * c[2] - b[2] * c[0]) +
          a[2] * (b[0] * c[1] - b[1] * c[0])) /
         6.0;
  }
  return v;
}

/** Every neighbour entry agrees with the triangles (shared edge, symmetric). */
void ExpectNeighborsValid(const Surface& s) {
  ASSERT_EQ(s.neighbors.size(), s.triangles.size());
  for (std::size_t t = 0; t < s.TriangleCount(); ++t) {
    for (int k = 0; k < 3; ++k) {
      const int32_t u = s.neighbors[3 * t + k];
      if (u < 0) continue;
      const uint32_t a = s.triangles[3 * t + k],
                     b = s.triangles[3 * t + (k + 1) % 3];
      bool found = false;
      for (int m = 0; m < 3; ++m) {
        const uint32_t c = s.triangles[3 * u + m],
                       d = s.triangles[3 * u + (m + 1) % 3];
        if ((c == a && d == b) || (c == b && d == a)) {
          found = true;
          EXPECT_EQ(s.neighbors[3 * u + m], static_cast<int32_t>(t));
        }
      }
      EXPECT_TRUE(found) << "triangle " << t << " edge " << k;
    }
  }
}

// ---------------------------------------------------------------------------------------

TEST(Repair, ClosedCubeUnchanged) {
  const RepairResult r = RepairSurface(ToSoup(Cube(4)));
  ASSERT_EQ(r.status, Status::kOk) << r.message;
  EXPECT_EQ(r.stats.input_triangles, 192u);
  EXPECT_EQ(r.stats.triangles, 192u);
  EXPECT_EQ(r.stats.vertices, 6u * 16 + 2);
  EXPECT_EQ(r.stats.welded_exact, 3u * 192 - 98);
  EXPECT_EQ(r.stats.open_edges, 0u);
  EXPECT_EQ(r.stats.nonmanifold_edges, 0u);
  EXPECT_EQ(r.stats.shells, 1u);
  EXPECT_EQ(r.stats.flipped, 0u);
  EXPECT_NEAR(r.stats.volume, 8.0, 1e-9);
  EXPECT_NEAR(Volume(r.surface), 8.0, 1e-9);
  EXPECT_EQ(r.stats.bbox.min[0], -1.0);
  EXPECT_EQ(r.stats.bbox.max[2], 1.0);
  EXPECT_TRUE(r.warnings.empty());
  EXPECT_TRUE(ClosedAndConsistent(r.surface));
  ExpectNeighborsValid(r.surface);
  for (int32_t nb : r.surface.neighbors) EXPECT_GE(nb, 0);
  for (std::size_t t = 0; t < 192; ++t) EXPECT_EQ(r.surface.source[t], t);
}

TEST(Repair, NegativeZeroWeldsWithZero) {
  std::vector<Tri> cube = Cube(2);
  int changed = 0;
  for (Tri& t : cube) {
    for (float& f : t) {
      if (f == 0.0f && changed++ % 2 == 0) f = -0.0f;
    }
  }
  ASSERT_GT(changed, 0);
  const RepairResult r = RepairSurface(ToSoup(cube));
  EXPECT_EQ(r.stats.vertices, 26u);
  EXPECT_EQ(r.stats.open_edges, 0u);
  EXPECT_EQ(r.stats.welded_tolerance, 0u);
}

TEST(Repair, ToleranceWeldClosesTinyGaps) {
  std::vector<Tri> cube = Cube(3);
  cube[5][0] =
      std::nextafter(cube[5][0], 10.0f);  // one corner one float ulp off
  RepairOptions exact;
  exact.weld_tolerance = 0;
  const RepairResult open = RepairSurface(ToSoup(cube), exact);
  EXPECT_GT(open.stats.open_edges, 0u);
  RepairOptions loose;
  loose.weld_tolerance = 1e-6;
  const RepairResult closed = RepairSurface(ToSoup(cube), loose);
  ASSERT_EQ(closed.status, Status::kOk);
  EXPECT_EQ(closed.stats.open_edges, 0u);
  EXPECT_GE(closed.stats.welded_tolerance, 1u);
  EXPECT_TRUE(HasWarning(closed, "welded_tolerance"));
  EXPECT_TRUE(ClosedAndConsistent(closed.surface));
}

TEST(Repair, DefaultToleranceWeldsBelowOneBillionthOfDiagonal) {
  std::vector<Tri> cube =
      Cube(2);  // has vertices with zero coordinates; diagonal 3.46
  int moved = 0;
  for (float& f : cube[0]) {
    if (f == 0.0f && moved++ == 0) f = 1e-9f;
  }
  ASSERT_EQ(moved > 0, true);
  const RepairResult r = RepairSurface(ToSoup(cube));
  EXPECT_EQ(r.stats.welded_tolerance, 1u);
  EXPECT_EQ(r.stats.open_edges, 0u);
  EXPECT_EQ(r.stats.vertices, 26u);
}

TEST(Repair, ToleranceWeldDoesNotMergeDistinctVertices) {
  RepairOptions loose;
  loose.weld_tolerance =
      0.1;  // cube(10) vertices are 0.2 apart, diagonal 3.46 -> tol 0.35
  EXPECT_GT(RepairSurface(ToSoup(Cube(10)), loose).stats.welded_tolerance, 0u);
  loose.weld_tolerance = 0.05;  // tol 0.17 < 0.2
  const RepairResult r = RepairSurface(ToSoup(Cube(10)), loose);
  EXPECT_EQ(r.stats.welded_tolerance, 0u);
  EXPECT_EQ(r.stats.triangles, 1200u);
}

TEST(Repair, DropsRepeatedVertexAndCollinearSlivers) {
  std::vector<Tri> tris = Cube(2);
  const Tri repeated = {0, 1, 1, 0, 1, 1, 1, 1, 1};
  // Sliver along the cube edge from (-1,-1,-1) to (1,-1,-1) with its middle
  // vertex one float step off the line (like the corpus slivers).
  const Tri sliver = {-1, -1, -1, 0.3f, std::nextafter(-1.0f, 0.0f),
                      -1, 1,  -1, -1};
  tris.insert(tris.begin() + 3, repeated);
  tris.push_back(sliver);
  const RepairResult r = RepairSurface(ToSoup(tris));
  ASSERT_EQ(r.status, Status::kOk);
  EXPECT_EQ(r.stats.degenerate_removed, 2u);
  EXPECT_EQ(r.stats.triangles, 48u);
  EXPECT_EQ(r.stats.open_edges, 0u);
  EXPECT_TRUE(ClosedAndConsistent(r.surface));
  EXPECT_NE(WarningText(r, "degenerate_removed").find("input triangles 3, 49"),
            std::string::npos)
      << WarningText(r, "degenerate_removed");
  // Source numbering skips the dropped input triangle 3.
  EXPECT_EQ(r.surface.source[2], 2u);
  EXPECT_EQ(r.surface.source[3], 4u);
  // Unreferenced vertices (0.3,-1,-1) are not kept.
  EXPECT_EQ(r.stats.vertices, 26u);
}

TEST(Repair, KeepsThinButRealTriangles) {
  // Height 1e-4 over a base of 2: far above float noise, must stay.
  const std::vector<Tri> tris = {{-1, 0, 0, 1, 0, 0, 0, 1e-4f, 0}};
  const RepairResult r = RepairSurface(ToSoup(tris));
  EXPECT_EQ(r.stats.degenerate_removed, 0u);
  EXPECT_EQ(r.stats.open_edges, 3u);
}

TEST(Repair, DropsDuplicatesEitherOrientationKeepingFirst) {
  std::vector<Tri> tris = Cube(2);
  tris.push_back(tris[7]);
  tris.push_back(Flipped(tris[11]));
  const RepairResult r = RepairSurface(ToSoup(tris));
  EXPECT_EQ(r.stats.duplicates_removed, 2u);
  EXPECT_EQ(r.stats.triangles, 48u);
  EXPECT_TRUE(ClosedAndConsistent(r.surface));
  for (std::size_t t = 0; t < 48; ++t) EXPECT_EQ(r.surface.source[t], t);
  EXPECT_NE(WarningText(r, "duplicates_removed").find("48, 49"),
            std::string::npos);
}

TEST(Repair, OpenEdgesAndLoops) {
  std::vector<Tri> tris = Cube(3);
  tris.erase(tris.begin() + 10);
  tris.erase(tris.begin() + 60);  // a second hole on another face
  const RepairResult r = RepairSurface(ToSoup(tris));
  EXPECT_EQ(r.stats.open_edges, 6u);
  EXPECT_NE(WarningText(r, "open_edges")
                .find("6 open (boundary) edges in 2 boundary loops"),
            std::string::npos)
      << WarningText(r, "open_edges");
  int open = 0;
  for (int32_t n : r.surface.neighbors) open += n == Surface::kOpenEdge;
  EXPECT_EQ(open, 6);
  ExpectNeighborsValid(r.surface);
  EXPECT_GT(r.stats.volume, 0);
}

TEST(Repair, NonManifoldEdgeBetweenCubesSharingAnEdge) {
  const std::vector<Tri> tris =
      Concat(Cube(1, {0, 0, 0}, 1), Cube(1, {2, 2, 0}, 1));
  const RepairResult r = RepairSurface(ToSoup(tris));
  ASSERT_EQ(r.status, Status::kOk);
  EXPECT_EQ(r.stats.nonmanifold_edges, 1u);
  EXPECT_EQ(r.stats.shells, 1u);  // connected through the shared edge
  EXPECT_EQ(r.stats.flipped, 0u);
  EXPECT_NEAR(r.stats.volume, 16.0, 1e-9);
  int nm = 0;
  for (int32_t n : r.surface.neighbors) nm += n == Surface::kNonManifoldEdge;
  EXPECT_EQ(nm, 4);
  const std::string w = WarningText(r, "nonmanifold_edges");
  EXPECT_TRUE(w.find("(1 1 -1)-(1 1 1)") != std::string::npos ||
              w.find("(1 1 1)-(1 1 -1)") != std::string::npos)
      << w;
}

TEST(Repair, SeparateShellsAreCountedAndOrientedEach) {
  std::vector<Tri> b = Cube(2, {5, 0, 0}, 0.5f);
  for (Tri& t : b) t = Flipped(t);
  const RepairResult r = RepairSurface(ToSoup(Concat(Cube(2), b)));
  EXPECT_EQ(r.stats.shells, 2u);
  EXPECT_TRUE(HasWarning(r, "shells"));
  EXPECT_TRUE(HasWarning(r, "inverted_shells"));
  EXPECT_EQ(r.stats.flipped, b.size());
  EXPECT_NEAR(r.stats.volume, 9.0, 1e-9);
  EXPECT_TRUE(ClosedAndConsistent(r.surface));
  for (std::size_t t = 0; t < r.surface.TriangleCount(); ++t) {
    EXPECT_EQ(r.surface.shell[t], t < 48 ? 0u : 1u);
  }
}

TEST(Repair, InvertedCubeIsFlippedWhole) {
  std::vector<Tri> tris = Cube(3);
  for (Tri& t : tris) t = Flipped(t);
  const RepairResult r = RepairSurface(ToSoup(tris));
  EXPECT_EQ(r.stats.flipped, tris.size());
  EXPECT_NEAR(r.stats.volume, 8.0, 1e-9);
  EXPECT_TRUE(HasWarning(r, "inverted_shells"));
  EXPECT_TRUE(HasWarning(r, "reoriented"));
  ExpectNeighborsValid(r.surface);
}

TEST(Repair, NestedShellBecomesCavity) {
  // Both shells outward in the file: the inner one must end up facing into the
  // void.
  const RepairResult r =
      RepairSurface(ToSoup(Concat(Cube(3), Cube(2, {0.1f, 0, 0}, 0.5f))));
  EXPECT_NEAR(r.stats.volume, 8.0 - 1.0, 1e-6);  // 0.1f is not exact
  EXPECT_NEAR(Volume(r.surface), 7.0, 1e-6);
  EXPECT_EQ(r.stats.flipped, 48u);
  EXPECT_TRUE(HasWarning(r, "cavities"));
  EXPECT_FALSE(HasWarning(r, "self_intersection_suspected"));
}

TEST(Repair, OverlappingShellsAreReported) {
  const RepairResult r =
      RepairSurface(ToSoup(Concat(Cube(4), Cube(4, {1, 0.5f, 0.25f}, 1))));
  EXPECT_TRUE(HasWarning(r, "self_intersection_suspected"));
  EXPECT_EQ(r.stats.flipped, 0u);
  EXPECT_NEAR(r.stats.volume, 16.0, 1e-9);
}

TEST(Repair, MoebiusStripIsNonOrientable) {
  const int n = 24;
  auto pt = [&](int i, float sign, float* p) {
    if (i == n) i = 0, sign = -sign;  // the half twist
    const double th = 2 * 3.14159265358979 * i / n;
    const double d[3] = {std::cos(th / 2) * std::cos(th),
                         std::cos(th / 2) * std::sin(th), std::sin(th / 2)};
    p[0] = static_cast<float>(std::cos(th) + sign * 0.3 * d[0]);
    p[1] = static_cast<float>(std::sin(th) + sign * 0.3 * d[1]);
    p[2] = static_cast<float>(sign * 0.3 * d[2]);
  };
  std::vector<Tri> tris;
  for (int i = 0; i < n; ++i) {
    Tri a, b;
    pt(i, 1, &a[0]), pt(i, -1, &a[3]), pt(i + 1, -1, &a[6]);
    pt(i, 1, &b[0]), pt(i + 1, -1, &b[3]), pt(i + 1, 1, &b[6]);
    tris.push_back(a), tris.push_back(b);
  }
  const RepairResult r = RepairSurface(ToSoup(tris));
  ASSERT_EQ(r.status, Status::kOk) << r.message;
  EXPECT_TRUE(HasWarning(r, "non_orientable"));
  EXPECT_EQ(r.stats.open_edges, 2u * n);
  EXPECT_NE(WarningText(r, "open_edges").find("in 1 boundary loops"),
            std::string::npos)
      << WarningText(r, "open_edges");
  EXPECT_EQ(r.stats.shells, 1u);
}

TEST(Repair, EmptyInputs) {
  EXPECT_EQ(RepairSurface(TriangleSoup{}).status, Status::kEmptyInput);
  const RepairResult r = RepairSurface(
      ToSoup({{0, 0, 0, 0, 0, 0, 1, 1, 1}, {0, 0, 0, 1, 1, 1, 2, 2, 2}}));
  EXPECT_EQ(r.status, Status::kEmptyInput);
  EXPECT_EQ(r.message,
            "no triangles left after removing 2 degenerate and 0 duplicate "
            "triangles");
}

TEST(Repair, RejectsNonFiniteAndBadOptions) {
  TriangleSoup s = ToSoup(Cube(1));
  RepairOptions bad;
  bad.weld_tolerance = -1;
  EXPECT_EQ(RepairSurface(s, bad).status, Status::kInvalidOption);
  s.corners[13] = std::nanf("");
  const RepairResult r = RepairSurface(s);
  EXPECT_EQ(r.status, Status::kInvalidStl);
  EXPECT_NE(r.message.find("triangle 1"), std::string::npos);
}

TEST(Repair, DeterministicAcrossRuns) {
  std::vector<Tri> tris = Concat(Cube(5), Cube(3, {0.2f, 0.1f, 0}, 0.3f));
  for (std::size_t i = 0; i < tris.size(); i += 3) tris[i] = Flipped(tris[i]);
  const RepairResult a = RepairSurface(ToSoup(tris)),
                     b = RepairSurface(ToSoup(tris));
  EXPECT_EQ(a.surface.positions, b.surface.positions);
  EXPECT_EQ(a.surface.triangles, b.surface.triangles);
  EXPECT_EQ(a.surface.neighbors, b.surface.neighbors);
}

/** Property: shuffled and randomly flipped closed meshes come back consistent
 * and outward, and exactly the flipped triangles are flipped back. */
TEST(RepairProperty, ShuffledFlippedCubesReorient) {
  std::mt19937 rng(42);
  for (int trial = 0; trial < 30; ++trial) {
    const int n = 1 + trial % 6;
    std::vector<Tri> tris =
        Cube(n, {0.3f * trial, -1.0f, 2.0f}, 0.5f + 0.1f * (trial % 4));
    std::shuffle(tris.begin(), tris.end(), rng);
    std::vector<bool> flipped(tris.size());
    std::size_t nflip = 0;
    const double p = std::uniform_real_distribution<double>(0, 1)(rng);
    for (std::size_t t = 0; t < tris.size(); ++t) {
      flipped[t] = std::bernoulli_distribution(p)(rng);
      if (flipped[t]) tris[t] = Flipped(tris[t]), ++nflip;
    }
    const RepairResult r = RepairSurface(ToSoup(tris));
    ASSERT_EQ(r.status, Status::kOk);
    EXPECT_TRUE(ClosedAndConsistent(r.surface)) << "trial " << trial;
    const double h = 0.5 + 0.1 * (trial % 4);
    EXPECT_NEAR(Volume(r.surface), 8 * h * h * h, 1e-5) << "trial " << trial;
    EXPECT_EQ(r.stats.flipped, nflip) << "trial " << trial;
    for (std::size_t t = 0; t < r.surface.TriangleCount(); ++t) {
      // Output triangle t is input triangle source[t]; was it reversed back iff
      // flipped?
      const uint32_t s = r.surface.source[t];
      const double* a = &r.surface.positions[3 * r.surface.triangles[3 * t]];
      const double* b =
          &r.surface.positions[3 * r.surface.triangles[3 * t + 1]];
      const bool same_first_two =
          (a[0] == tris[s][0] && a[1] == tris[s][1] && a[2] == tris[s][2] &&
           b[0] == tris[s][3] && b[1] == tris[s][4] && b[2] == tris[s][5]);
      if (!flipped[s]) {
        EXPECT_TRUE(same_first_two) << "trial " << trial << " t " << t;
      }
    }
  }
}

// ---------------------------------------------------------------------------------------
// Corpus

RepairResult RepairFile(const std::string& path) {
  const io::StlReadResult in = io::ReadStlFile(path);
  EXPECT_EQ(in.status, Status::kOk) << in.message;
  return RepairSurface(in.soup);
}

RepairResult RepairBad(const std::string& name) {
  return RepairFile(kShared + "/corpus/bad/" + name);
}

TEST(RepairCorpus, PublicModelsAreWatertightAndOutward) {
  for (const char* name :
       {"anchor", "blobby", "cheburashka", "cube_meshed", "dragknob", "fan",
        "fandisk", "homer", "joint", "mech_test", "pinion", "rocker_arm",
        "scad_example001", "scad_example019", "scad_logo", "sphere", "spool",
        "spot", "u_block"}) {
    const RepairResult r =
        RepairFile(kShared + "/corpus/public/" + name + ".stl");
    ASSERT_EQ(r.status, Status::kOk) << name << ": " << r.message;
    EXPECT_EQ(r.stats.open_edges, 0u) << name;
    EXPECT_EQ(r.stats.nonmanifold_edges, 0u) << name;
    EXPECT_EQ(r.stats.degenerate_removed, 0u) << name;
    EXPECT_EQ(r.stats.duplicates_removed, 0u) << name;
    EXPECT_EQ(r.stats.flipped, 0u) << name;
    EXPECT_GT(r.stats.volume, 0) << name;
    EXPECT_TRUE(ClosedAndConsistent(r.surface)) << name;
  }
}

TEST(RepairCorpus, InvertedSpotFlippedWhole) {
  const RepairResult r = RepairBad("inverted_normals_spot.stl");
  const RepairResult ref = RepairFile(kShared + "/corpus/public/spot.stl");
  EXPECT_EQ(r.stats.flipped, 5856u);
  EXPECT_GT(r.stats.volume, 0);
  EXPECT_NEAR(r.stats.volume, ref.stats.volume, 1e-9 * ref.stats.volume);
  EXPECT_TRUE(HasWarning(r, "inverted_shells"));
  EXPECT_TRUE(ClosedAndConsistent(r.surface));
}

TEST(RepairCorpus, MixedOrientationRotorConsistentAndOutward) {
  const RepairResult r = RepairBad("mixed_orientation_rotor.stl");
  EXPECT_EQ(r.stats.open_edges, 0u);
  EXPECT_GT(r.stats.flipped, 1200u / 5);  // README: about 30% reversed
  EXPECT_LT(r.stats.flipped, 1200u / 2);
  EXPECT_GT(r.stats.volume, 0);
  EXPECT_TRUE(ClosedAndConsistent(r.surface));
  EXPECT_FALSE(HasWarning(r, "inverted_shells"));
}

TEST(RepairCorpus, DegenerateJointDropsFortyAndIsWatertight) {
  const RepairResult r = RepairBad("degenerate_triangles_joint.stl");
  const RepairResult ref = RepairFile(kShared + "/corpus/public/joint.stl");
  EXPECT_EQ(r.stats.degenerate_removed, 40u);
  EXPECT_EQ(r.stats.triangles, ref.stats.triangles);
  EXPECT_EQ(r.stats.open_edges, 0u);
  EXPECT_EQ(r.stats.nonmanifold_edges, 0u);
  EXPECT_NEAR(r.stats.volume, ref.stats.volume, 1e-9);
  EXPECT_TRUE(ClosedAndConsistent(r.surface));
}

TEST(RepairCorpus, DuplicatePinionDropsAndIsWatertight) {
  const RepairResult r = RepairBad("duplicate_facets_pinion.stl");
  EXPECT_EQ(r.stats.duplicates_removed, 130u);
  EXPECT_EQ(r.stats.triangles, 1300u);
  EXPECT_EQ(r.stats.open_edges, 0u);
  EXPECT_EQ(r.stats.nonmanifold_edges, 0u);
  EXPECT_TRUE(ClosedAndConsistent(r.surface));
}

TEST(RepairCorpus, NonManifoldExample017ReportsSixteenEdges) {
  const RepairResult r = RepairBad("nonmanifold_scad_example017.stl");
  ASSERT_EQ(r.status, Status::kOk);
  EXPECT_EQ(r.stats.nonmanifold_edges, 16u);
  EXPECT_NE(WarningText(r, "nonmanifold_edges").find("16 non-manifold edges"),
            std::string::npos);
  EXPECT_EQ(r.stats.flipped,
            0u);  // OpenSCAD output is already consistently oriented
  EXPECT_GT(r.stats.volume, 0);
}

TEST(RepairCorpus, OpenModelsCountOpenEdges) {
  const RepairResult e = RepairBad("open_holes_elephant.stl");
  EXPECT_GT(e.stats.open_edges, 0u);
  EXPECT_TRUE(HasWarning(e, "open_edges"));
  EXPECT_GT(e.stats.volume, 0);
  const RepairResult t = RepairBad("open_teapot.stl");
  EXPECT_GT(t.stats.open_edges, 0u);
  EXPECT_TRUE(HasWarning(t, "open_edges"));
  EXPECT_GT(t.stats.volume, 0);
  // Boundary count is independent of the repair: edges used once.
  for (const RepairResult* r : {&e, &t}) {
    std::map<std::pair<uint32_t, uint32_t>, int> undirected;
    for (const auto& [edge, n] : DirectedEdges(r->surface)) {
      undirected[std::minmax(edge.first, edge.second)] += n;
    }
    std::size_t once = 0;
    for (const auto& [edge, n] : undirected) once += n == 1;
    EXPECT_EQ(r->stats.open_edges, once);
  }
}

TEST(RepairCorpus, SelfIntersectingSpheresWarn) {
  const RepairResult r = RepairBad("self_intersecting_two_spheres.stl");
  EXPECT_EQ(r.stats.shells, 2u);
  EXPECT_TRUE(HasWarning(r, "self_intersection_suspected"));
  EXPECT_EQ(r.stats.open_edges, 0u);
  EXPECT_GT(r.stats.volume, 0);
}

TEST(RepairCorpus, AsciiUBlockMatchesBinary) {
  const RepairResult a = RepairBad("ascii_crlf_u_block.stl");
  const RepairResult b = RepairFile(kShared + "/corpus/public/u_block.stl");
  EXPECT_EQ(a.stats.triangles, b.stats.triangles);
  EXPECT_EQ(a.stats.vertices, b.stats.vertices);
  EXPECT_EQ(a.stats.open_edges, 0u);
  EXPECT_TRUE(a.stats.ascii);
  EXPECT_NEAR(a.stats.volume, b.stats.volume, 1e-5 * b.stats.volume);
}


}  // namespace
}  // namespace hex::geometry
