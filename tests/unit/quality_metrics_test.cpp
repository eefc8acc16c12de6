// Tests of the Verdict hex metrics: analytic values, invariances, the 24
// orientation- preserving relabellings, degenerate cells, and a numerical
// comparison with VTK 9.1's vtkMeshQuality (python3-vtk9) on random hexes.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "common/required_tool.h"
#include "core/mesh/hex_topology.h"
#include "core/quality/hex_quality.h"

namespace hex::quality {
namespace {

using Mat3 = std::array<std::array<double, 3>, 3>;

HexPoints UnitCube() {
  HexPoints p;
  for (int i = 0; i < 8; ++i) {
    for (int k = 0; k < 3; ++k) p[i][k] = mesh::kHexCorner[i][k];
  }
  return p;
}

HexPoints Transform(const HexPoints& p, const Mat3& r, double scale,
                    const std::array<double, 3>& t) {
  HexPoints q;
  for (int i = 0; i < 8; ++i) {
    for (int k = 0; k < 3; ++k) {
      q[i][k] = t[k] + scale * (r[k][0] * p[i][0] + r[k][1] * p[i][1] +
                                r[k][2] * p[i][2]);
    }
  }
  return q;
}

Mat3 RotationFromAngles(double a, double b, double c) {
  const Mat3 rz{{{std::cos(a), -std::sin(a), 0},
                 {std::sin(a), std::cos(a), 0},
                 {0, 0, 1}}};
  const Mat3 ry{{{std::cos(b), 0, std::sin(b)},
                 {0, 1, 0},
                 {-std::sin(b), 0, std::cos(b)}}};
  const Mat3 rx{{{1, 0, 0},
                 {0, std::cos(c), -std::sin(c)},
                 {0, std::sin(c), std::cos(c)}}};
  auto mul = [](const Mat3& x, const Mat3& y) {
    Mat3 z{};
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j)
        for (int k = 0; k < 3; ++k) z[i][j] += x[i][k] * y[k][j];
    return z;
  };
  return mul(rz, mul(ry, rx));
}

HexPoints Perturbed(std::mt19937_64& rng, double sigma) {
  std::normal_distribution<double> n(0.0, sigma);
  HexPoints p = UnitCube();
  for (auto& v : p)
    for (double& x : v) x += n(rng);
  return p;
}

int Det3(const int m[3][3]) {
  return m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) -
         m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0]) +
         m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
}

/** Node relabellings induced by the 48 signed permutation matrices; `sign`
 * picks det. */
std::vector<std::array<int, 8>> CubeSymmetries(int sign) {
  std::vector<std::array<int, 8>> out;
  const int perms[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2},
                           {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
  for (const auto& pm : perms) {
    for (int s = 0; s < 8; ++s) {
      int m[3][3] = {};
      for (int r = 0; r < 3; ++r) m[r][pm[r]] = (s >> r & 1) ? -1 : 1;
      if (Det3(m) != sign) continue;
      std::array<int, 8> map{};
      for (int i = 0; i < 8; ++i) {
        int c[3];
        for (int r = 0; r < 3; ++r) {
          int v = 0;
          for (int k = 0; k < 3; ++k)
            v += m[r][k] * (2 * mesh::kHexCorner[i][k] - 1);
          c[r] = (v + 1) / 2;
        }
        for (int j = 0; j < 8; ++j) {
          if (mesh::kHexCorner[j][0] == c[0] &&
              mesh::kHexCorner[j][1] == c[1] && mesh::kHexCorner[j][2] == c[2])
            map[i] = j;
        }
      }
      out.push_back(map);
    }
  }
  return out;
}

HexPoints Relabel(const HexPoints& p, const std::array<int, 8>& map) {
  HexPoints q;
  for (int i = 0; i < 8; ++i) q[i] = p[map[i]];
  return q;
}

TEST(HexQuality, UnitCubeIsPerfect) {
  const HexPoints p = UnitCube();
  EXPECT_NEAR(ScaledJacobian(p), 1.0, 1e-14);
  EXPECT_NEAR(Condition(p), 1.0, 1e-14);
  EXPECT_NEAR(ShapeMetric(p), 1.0, 1e-14);
}

TEST(HexQuality, SimilarityTransformsKeepCubePerfect) {
  const Mat3 r = RotationFromAngles(0.3, -1.1, 2.2);
  for (double scale : {1e-3, 0.37, 1.0, 250.0}) {
    const HexPoints p = Transform(UnitCube(), r, scale, {10.0, -3.5, 7.25});
    EXPECT_NEAR(ScaledJacobian(p), 1.0, 1e-12) << scale;
    EXPECT_NEAR(Condition(p), 1.0, 1e-12) << scale;
    EXPECT_NEAR(ShapeMetric(p), 1.0, 1e-12) << scale;
  }
}

TEST(HexQuality, SimilarityTransformsKeepDistortedValues) {
  std::mt19937_64 rng(7);
  const HexPoints p = Perturbed(rng, 0.15);
  const Mat3 r = RotationFromAngles(-0.7, 0.4, 1.9);
  const HexPoints q = Transform(p, r, 3.5, {-1.0, 2.0, 100.0});
  EXPECT_NEAR(ScaledJacobian(q), ScaledJacobian(p), 1e-12);
  EXPECT_NEAR(Condition(q), Condition(p), 1e-12);
  EXPECT_NEAR(ShapeMetric(q), ShapeMetric(p), 1e-12);
  EXPECT_LT(ScaledJacobian(p), 1.0);
  EXPECT_GT(Condition(p), 1.0);
}

TEST(HexQuality, ShearedCubeAnalytic) {
  // x += s z: a parallelepiped, every frame is [[1,0,s],[0,1,0],[0,0,1]].
  for (double s : {0.25, 0.5, 1.0, 3.0}) {
    HexPoints p = UnitCube();
    for (int i = 4; i < 8; ++i) p[i][0] += s;
    EXPECT_NEAR(ScaledJacobian(p), 1.0 / std::sqrt(1.0 + s * s), 1e-14) << s;
    EXPECT_NEAR(Condition(p), 1.0 + s * s / 3.0, 1e-13) << s;
    EXPECT_NEAR(ShapeMetric(p), 3.0 / (3.0 + s * s), 1e-14) << s;
  }
}

TEST(HexQuality, TaperedCubeAnalytic) {
  // Top face shrunk by k about the axis: corners see a lean d = (1-k)/2 in x
  // and y.
  const double k = 0.5, d = (1 - k) / 2;
  HexPoints p = UnitCube();
  for (int i = 4; i < 8; ++i) {
    p[i][0] = 0.5 + k * (p[i][0] - 0.5);
    p[i][1] = 0.5 + k * (p[i][1] - 0.5);
  }
  EXPECT_NEAR(ScaledJacobian(p), 1.0 / std::sqrt(1.0 + 2 * d * d), 1e-14);
  const double top = std::sqrt((2 * k * k + 2 * d * d + 1) *
                               (k * k * k * k + 2 * k * k * (1 + d * d))) /
                     (k * k) / 3.0;
  const double bottom = (3 + 2 * d * d) / 3.0;
  EXPECT_NEAR(Condition(p), std::fmax(top, bottom), 1e-13);
  EXPECT_NEAR(ShapeMetric(p), 8.0 / (4 * top + 4 * bottom), 1e-13);
}

TEST(HexQuality, MirroredCubeIsInverted) {
  HexPoints p = UnitCube();
  for (auto& v : p) v[0] = -v[0];
  EXPECT_NEAR(ScaledJacobian(p), -1.0, 1e-14);
  EXPECT_TRUE(std::isinf(Condition(p)));
  EXPECT_EQ(ShapeMetric(p), 0.0);
}

TEST(HexQuality, CentreFrameCountsForScaledJacobian) {
  // All eight corners are positive but the principal axes are inverted; VTK 9.1
  // gives -0.9928984711794665 for this cell.
  const HexPoints p{{{1.31203082, -0.40962453, 0.37792818},
                     {1.30446187, -0.33418151, 0.9156466},
                     {0.43505259, 1.06833888, -0.0614104},
                     {0.49952358, 1.19964437, 0.95705098},
                     {0.61593639, -0.49964163, 0.42837538},
                     {0.71173948, -0.41964273, 0.99074257},
                     {0.85623486, 1.12954444, -0.11624869},
                     {0.96767492, 1.25357039, 0.96792898}}};
  EXPECT_NEAR(ScaledJacobian(p), -0.99289847, 1e-6);
  EXPECT_TRUE(
      std::isfinite(Condition(p)));  // the condition uses the corners only
  EXPECT_GT(ShapeMetric(p), 0.0);
}

TEST(HexQuality, TwentyFourRotationsOfTheOrderingAgree) {
  const auto rotations = CubeSymmetries(+1);
  ASSERT_EQ(rotations.size(), 24u);
  std::set<std::array<int, 8>> distinct(rotations.begin(), rotations.end());
  EXPECT_EQ(distinct.size(), 24u);
  std::mt19937_64 rng(11);
  for (int trial = 0; trial < 20; ++trial) {
    const HexPoints p = Perturbed(rng, trial < 10 ? 0.1 : 0.3);
    const double sj = ScaledJacobian(p), cond = Condition(p),
                 shape = ShapeMetric(p);
    for (const auto& map : rotations) {
      const HexPoints q = Relabel(p, map);
      EXPECT_NEAR(ScaledJacobian(q), sj, 1e-12);
      if (std::isinf(cond)) {
        EXPECT_TRUE(std::isinf(Condition(q)));
      } else {
        EXPECT_NEAR(Condition(q), cond, 1e-12 * cond);
      }
      EXPECT_NEAR(ShapeMetric(q), shape, 1e-12);
    }
  }
}

TEST(HexQuality, MirrorRelabellingsInvertTheCube) {
  const auto mirrors = CubeSymmetries(-1);
  ASSERT_EQ(mirrors.size(), 24u);
  for (const auto& map : mirrors) {
    EXPECT_NEAR(ScaledJacobian(Relabel(UnitCube(), map)), -1.0, 1e-14);
  }
}

TEST(HexQuality, DegenerateCellsGiveZeroWithoutNan) {
  HexPoints collapsed = UnitCube();
  collapsed[1] = collapsed[0];  // zero-length edge 0-1
  HexPoints flat = UnitCube();
  for (int i = 4; i < 8; ++i) flat[i] = flat[i - 4];
  HexPoints point{};  // all eight nodes at the origin
  for (const HexPoints& p : {collapsed, flat, point}) {
    const double sj = ScaledJacobian(p);
    EXPECT_FALSE(std::isnan(sj));
    EXPECT_EQ(sj, 0.0);
    EXPECT_TRUE(std::isinf(Condition(p)));
    EXPECT_EQ(ShapeMetric(p), 0.0);
  }
}

HexMesh MeshOf(const std::vector<HexPoints>& cells) {
  HexMesh m;
  for (const HexPoints& p : cells) {
    for (int i = 0; i < 8; ++i) {
      m.hexes.push_back(static_cast<uint32_t>(m.positions.size() / 3));
      m.positions.insert(m.positions.end(), p[i].begin(), p[i].end());
    }
    m.level.push_back(0);
    m.origin.push_back(0);
  }
  return m;
}

TEST(HexQuality, SummarizeCountsAndHistogram) {
  HexPoints sheared = UnitCube();
  for (int i = 4; i < 8; ++i) sheared[i][0] += 1.0;
  HexPoints mirrored = UnitCube();
  for (auto& v : mirrored) v[0] = -v[0] - 5;
  const HexMesh m = MeshOf({UnitCube(), sheared, mirrored});
  std::vector<float> sj;
  const QualitySummary s = Summarize(m, &sj);
  ASSERT_EQ(sj.size(), 3u);
  EXPECT_NEAR(sj[0], 1.0f, 1e-6);
  EXPECT_NEAR(sj[1], 1.0f / std::sqrt(2.0f), 1e-6);
  EXPECT_NEAR(sj[2], -1.0f, 1e-6);
  EXPECT_EQ(s.hexes, 3u);
  EXPECT_NEAR(s.min_scaled_jacobian, -1.0, 1e-12);
  EXPECT_NEAR(s.mean_scaled_jacobian, (1.0 + std::sqrt(0.5) - 1.0) / 3.0,
              1e-12);
  EXPECT_EQ(s.inverted, 1u);
  EXPECT_NEAR(s.condition_in_1_2_fraction, 2.0 / 3.0, 1e-12);
  EXPECT_TRUE(std::isinf(s.max_condition));
  std::array<std::size_t, 20> expected{};
  expected[0] = 1;   // -1
  expected[17] = 1;  // 0.707
  expected[19] = 1;  // 1
  EXPECT_EQ(s.sj_histogram, expected);
}

TEST(HexQuality, SummarizeEmptyMesh) {
  std::vector<float> sj{1.0f};
  const QualitySummary s = Summarize(HexMesh{}, &sj);
  EXPECT_EQ(s.hexes, 0u);
  EXPECT_TRUE(sj.empty());
  EXPECT_EQ(s.inverted, 0u);
}

TEST(HexQuality, NonFiniteCoordinatesAreNotHidden) {
  HexPoints p = UnitCube();
  p[6][2] = std::nan("");
  EXPECT_TRUE(std::isnan(ScaledJacobian(p)));
  EXPECT_TRUE(std::isnan(Condition(p)));
  EXPECT_EQ(ShapeMetric(p), 0.0);
  HexPoints q = UnitCube();  // NaN in node 0: the first corner and the centre
  q[0][0] = std::nan("");
  EXPECT_TRUE(std::isnan(ScaledJacobian(q)));
  EXPECT_TRUE(std::isnan(Condition(q)));
  std::vector<float> sj;
  const QualitySummary s = Summarize(MeshOf({UnitCube(), p}), &sj);
  EXPECT_EQ(sj[1], 0.0f);
  EXPECT_EQ(s.min_scaled_jacobian, 0.0);
  EXPECT_NEAR(s.condition_in_1_2_fraction, 0.5, 1e-12);
}

TEST(HexQuality, SummarizeBadNodeIndexIsDegenerate) {
  HexMesh m = MeshOf({UnitCube()});
  m.hexes[3] = 1000;
  std::vector<float> sj;
  const QualitySummary s = Summarize(m, &sj);
  EXPECT_EQ(sj[0], 0.0f);
  EXPECT_EQ(s.min_scaled_jacobian, 0.0);
}

// ------------------------------------------------------------ comparison with
// VTK 9.1

std::vector<HexPoints> RandomHexes() {
  std::mt19937_64 rng(2024);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<HexPoints> cells;
  for (int i = 0; i < 60; ++i)
    cells.push_back(Perturbed(rng, 0.05 + 0.005 * i));
  for (int i = 0; i < 30; ++i) {  // sheared and stretched parallelepipeds
    HexPoints p = UnitCube();
    for (auto& v : p) {
      v[0] += u(rng) * v[2] + 0.5 * u(rng) * v[1];
      v[1] *= 1.0 + 0.8 * u(rng);
    }
    cells.push_back(Transform(p, RotationFromAngles(u(rng), u(rng), u(rng)),
                              2.0, {1, 2, 3}));
  }
  for (int i = 0; i < 20; ++i) {  // twisted top face, up to 170 degrees
    HexPoints p = UnitCube();
    const double a = 0.15 * i, h = 0.2 + 0.05 * i;
    for (int j = 4; j < 8; ++j) {
      const double x = p[j][0] - 0.5, y = p[j][1] - 0.5;
      p[j] = {0.5 + std::cos(a) * x - std::sin(a) * y,
              0.5 + std::sin(a) * x + std::cos(a) * y, h};
    }
    cells.push_back(p);
  }
  for (int i = 0; i < 20; ++i) {  // inverted: mirrored perturbed cubes
    HexPoints p = Perturbed(rng, 0.1);
    for (auto& v : p) v[1] = -v[1];
    cells.push_back(p);
  }
  HexPoints collapsed = UnitCube();
  collapsed[6] = collapsed[2];
  cells.push_back(collapsed);
  return cells;
}

std::string LegacyVtk(const std::vector<HexPoints>& cells) {
  std::string s =
      "# vtk DataFile Version 3.0\nrandom hexes\nASCII\nDATASET "
      "UNSTRUCTURED_GRID\n";
  char buf[128];
  s += "POINTS " + std::to_string(8 * cells.size()) + " double\n";
  for (const HexPoints& p : cells) {
    for (const auto& v : p) {
      std::snprintf(buf, sizeof buf, "%.17g %.17g %.17g\n", v[0], v[1], v[2]);
      s += buf;
    }
  }
  s += "CELLS " + std::to_string(cells.size()) + " " +
       std::to_string(9 * cells.size()) + "\n";
  for (std::size_t c = 0; c < cells.size(); ++c) {
    s += "8";
    for (int i = 0; i < 8; ++i) (s += ' ') += std::to_string(8 * c + i);
    s += "\n";
  }
  s += "CELL_TYPES " + std::to_string(cells.size()) + "\n";
  for (std::size_t c = 0; c < cells.size(); ++c) s += "12\n";
  return s;
}

constexpr const char* kVtkQualityScript = R"PY(
import sys
try:
    import vtk
except ImportError:
    sys.exit(77)
r = vtk.vtkUnstructuredGridReader()
r.SetFileName(sys.argv[1])
r.Update()
with open(sys.argv[2], "w") as out:
    for setter in ("SetHexQualityMeasureToScaledJacobian", "SetHexQualityMeasureToCondition"):
        q = vtk.vtkMeshQuality()
        q.SetInputData(r.GetOutput())
        getattr(q, setter)()
        q.Update()
        a = q.GetOutput().GetCellData().GetArray("Quality")
        out.write(" ".join(repr(a.GetValue(i)) for i in range(a.GetNumberOfTuples())) + "\n")
)PY";

TEST(HexQuality, MatchesVtkMeshQuality) {
  namespace fs = std::filesystem;
  const fs::path dir =
      fs::temp_directory_path() / ("hexq_vtk_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const std::vector<HexPoints> cells = RandomHexes();
  std::ofstream(dir / "cells.vtk") << LegacyVtk(cells);
  std::ofstream(dir / "q.py") << kVtkQualityScript;
  const std::string cmd = "/usr/bin/python3 " + (dir / "q.py").string() + " " +
                          (dir / "cells.vtk").string() + " " +
                          (dir / "vtk.txt").string();
  const int rc = std::system(cmd.c_str());
  if (rc == -1 || !WIFEXITED(rc) || WEXITSTATUS(rc) == 77 ||
      WEXITSTATUS(rc) == 127) {
    fs::remove_all(dir);
    HEX_REQUIRE_TOOL_OR_SKIP("python3 with vtk not available (" << cmd << ")");
  }
  ASSERT_EQ(WEXITSTATUS(rc), 0) << cmd;
  std::ifstream in(dir / "vtk.txt");
  std::vector<double> vtk_sj(cells.size()), vtk_cond(cells.size());
  for (double& v : vtk_sj) ASSERT_TRUE(in >> v);
  for (double& v : vtk_cond) ASSERT_TRUE(in >> v);
  int inverted = 0, degenerate = 0;
  for (std::size_t c = 0; c < cells.size(); ++c) {
    const double sj = ScaledJacobian(cells[c]), cond = Condition(cells[c]);
    if (vtk_sj[c] >= 1e29) {
      EXPECT_EQ(sj, 0.0) << "cell " << c;
      ++degenerate;
    } else {
      EXPECT_NEAR(sj, vtk_sj[c], 1e-9) << "cell " << c;
    }
    if (vtk_cond[c] >= 1e29) {
      EXPECT_TRUE(std::isinf(cond)) << "cell " << c << " ours " << cond;
    } else {
      EXPECT_NEAR(cond, vtk_cond[c], 1e-9 * vtk_cond[c]) << "cell " << c;
    }
    inverted += sj < 0;
  }
  EXPECT_GE(inverted, 20);  // the set really exercises inverted cells
  EXPECT_EQ(degenerate, 1);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace hex::quality
