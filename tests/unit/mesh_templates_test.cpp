// The 3-refinement templates placed alone: every admissible pattern's elements fill the
// leaf, are positive, meet face to face, and split each leaf face by the face pattern of
// its marks (computed here independently of the templates), so neighbours conform.
#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <map>
#include <set>

#include "core/mesh/hex_topology.h"
#include "core/mesh/templates.h"
#include "core/quality/hex_quality.h"

namespace hex {
namespace {

using mesh::TemplateHex;
using P3 = std::array<int, 3>;
using Face = std::array<P3, 4>;

constexpr uint8_t kFaceMask[6] = {0x0f, 0xf0, 0x33, 0xcc, 0x66, 0x99};

quality::HexPoints Points(const TemplateHex& h) {
  quality::HexPoints p;
  for (int i = 0; i < 8; ++i)
    for (int a = 0; a < 3; ++a) p[i][a] = h.p[i][a];
  return p;
}

Face SortedFace(const TemplateHex& h, int f) {
  Face q;
  for (int c = 0; c < 4; ++c) q[c] = h.p[mesh::kHexFaces[f][c]];
  std::sort(q.begin(), q.end());
  return q;
}

/** Volume of a hex by its 6 faces split into triangles about the centroid (exact for
 *  planar faces, and the 24 tets sum correctly for any hex). */
double Volume(const TemplateHex& h) {
  double c[3] = {0, 0, 0};
  for (const P3& p : h.p)
    for (int a = 0; a < 3; ++a) c[a] += p[a] / 8.0;
  double v = 0;
  for (int f = 0; f < 6; ++f) {
    double m[3] = {0, 0, 0};
    for (int k = 0; k < 4; ++k)
      for (int a = 0; a < 3; ++a) m[a] += h.p[mesh::kHexFaces[f][k]][a] / 4.0;
    for (int k = 0; k < 4; ++k) {
      const P3& p = h.p[mesh::kHexFaces[f][k]];
      const P3& q = h.p[mesh::kHexFaces[f][(k + 1) % 4]];
      double a[3], b[3], d[3];
      for (int x = 0; x < 3; ++x) a[x] = p[x] - c[x], b[x] = q[x] - c[x], d[x] = m[x] - c[x];
      v += (a[0] * (b[1] * d[2] - b[2] * d[1]) - a[1] * (b[0] * d[2] - b[2] * d[0]) +
            a[2] * (b[0] * d[1] - b[1] * d[0])) / 6.0;
    }
  }
  return v;
}

/** The expected 2D pattern of a leaf face, as sorted quads in 3D template coordinates.
 *  (u, v) are face coordinates with origin at face corner `o` and axes to the face
 *  corners `eu`, `ev`. */
std::set<Face> ExpectedFacePattern(int f, uint8_t marks) {
  const int* q = mesh::kHexFaces[f];
  auto corner = [](int k) {
    return P3{12 * mesh::kHexCorner[k][0], 12 * mesh::kHexCorner[k][1], 12 * mesh::kHexCorner[k][2]};
  };
  int n = 0, first = -1;
  for (int c = 0; c < 4; ++c)
    if ((marks >> q[c]) & 1) ++n, first = first < 0 ? c : first;
  // Rotate the face's corner list so that the marks start at index 0.
  int start = 0;
  if (n == 1) start = first;
  if (n == 2)
    for (int c = 0; c < 4; ++c)
      if (((marks >> q[c]) & 1) && ((marks >> q[(c + 1) % 4]) & 1)) start = c;
  P3 o = corner(q[start]), a = corner(q[(start + 1) % 4]), b = corner(q[(start + 3) % 4]);
  auto at = [&](double u, double v) {  // u along o->a, v along o->b, in thirds
    P3 p;
    for (int x = 0; x < 3; ++x)
      p[x] = static_cast<int>(o[x] + (a[x] - o[x]) * u / 3 + (b[x] - o[x]) * v / 3);
    return p;
  };
  std::vector<std::array<std::array<double, 2>, 4>> uv;
  if (n == 0) uv = {{{{0, 0}, {3, 0}, {3, 3}, {0, 3}}}};
  if (n == 1)
    uv = {{{{0, 0}, {1, 0}, {1, 1}, {0, 1}}},
          {{{1, 0}, {3, 0}, {3, 3}, {1, 1}}},
          {{{0, 1}, {1, 1}, {3, 3}, {0, 3}}}};
  if (n == 2) {
    for (int i = 0; i < 3; ++i) uv.push_back({{{double(i), 0}, {i + 1.0, 0}, {i + 1.0, 1}, {double(i), 1}}});
    uv.push_back({{{0, 1}, {1, 1}, {1, 2.25}, {0, 3}}});
    uv.push_back({{{1, 1}, {2, 1}, {2, 2.25}, {1, 2.25}}});
    uv.push_back({{{2, 1}, {3, 1}, {3, 3}, {2, 2.25}}});
    uv.push_back({{{1, 2.25}, {2, 2.25}, {3, 3}, {0, 3}}});
  }
  if (n == 4)
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j)
        uv.push_back({{{double(i), double(j)}, {i + 1.0, double(j)}, {i + 1.0, j + 1.0}, {double(i), j + 1.0}}});
  std::set<Face> out;
  for (const auto& quad : uv) {
    Face fq;
    for (int c = 0; c < 4; ++c) fq[c] = at(quad[c][0], quad[c][1]);
    std::sort(fq.begin(), fq.end());
    out.insert(fq);
  }
  return out;
}

/** Which leaf face (0-5) a sorted quad lies on, or -1. */
int OnLeafFace(const Face& q) {
  for (int a = 0; a < 3; ++a)
    for (int side : {0, 12}) {
      bool all = true;
      for (const P3& p : q) all &= p[a] == side;
      if (all) {
        // kHexFaces order: -z, +z, -y, +y, +x, -x.
        static constexpr int kFaceOf[3][2] = {{5, 4}, {2, 3}, {0, 1}};
        return kFaceOf[a][side ? 1 : 0];
      }
    }
  return -1;
}

TEST(TemplatesTest, EveryPatternIsAdmissibleOrClosedToOne) {
  int admissible = 0;
  for (int p = 0; p < 256; ++p) {
    uint8_t pat = static_cast<uint8_t>(p);
    if (mesh::Admissible(pat)) {
      ++admissible;
      EXPECT_EQ(mesh::ClosePattern(pat), pat);
      if (pat != 255) {
        EXPECT_GE(mesh::TemplateSymmetry(pat), 0);
        EXPECT_FALSE(mesh::TemplateElements(pat).empty());
      }
      continue;
    }
    uint8_t c = mesh::ClosePattern(pat);
    EXPECT_TRUE(mesh::Admissible(c)) << p;
    EXPECT_EQ(c & pat, pat) << "closure only adds marks: " << p;
    EXPECT_NE(c, pat);
    // All marks on one face -> that face; otherwise every corner.
    bool on_face = false;
    for (uint8_t f : kFaceMask) on_face |= (pat & ~f) == 0;
    EXPECT_EQ(std::popcount(c), on_face ? 4 : 8) << p;
  }
  // zero 1 + node 8 + edge 12 + face 6 + all 1.
  EXPECT_EQ(admissible, 28);
}

TEST(TemplatesTest, ClosureOfAMarkSetTerminatesWithinTwoPasses) {
  // Repeating the rule on a single cell: once closed, a pattern stays.
  for (int p = 0; p < 256; ++p) {
    uint8_t pat = static_cast<uint8_t>(p);
    int passes = 0;
    while (!mesh::Admissible(pat)) {
      pat = mesh::ClosePattern(pat);
      ASSERT_LE(++passes, 1) << p;
    }
  }
}

TEST(TemplatesTest, EachTemplateFillsTheLeafConformingly) {
  for (int p = 0; p < 255; ++p) {
    uint8_t pat = static_cast<uint8_t>(p);
    if (!mesh::Admissible(pat)) continue;
    const std::vector<TemplateHex>& hexes = mesh::TemplateElements(pat);
    double volume = 0;
    int fine = 0;
    std::map<Face, int> faces;
    for (const TemplateHex& h : hexes) {
      double v = Volume(h);
      EXPECT_GT(v, 0) << "pattern " << p;
      volume += v;
      fine += h.fine;
      EXPECT_GT(quality::ScaledJacobian(Points(h)), 0.3) << "pattern " << p;
      for (int f = 0; f < 6; ++f) ++faces[SortedFace(h, f)];
    }
    EXPECT_NEAR(volume, 12.0 * 12 * 12, 1e-9) << "pattern " << p;
    std::array<std::set<Face>, 6> on_face;
    for (const auto& [q, n] : faces) {
      ASSERT_LE(n, 2) << "pattern " << p;
      int lf = OnLeafFace(q);
      if (n == 1) {
        ASSERT_GE(lf, 0) << "pattern " << p << ": an inner face is used once";
        on_face[lf].insert(q);
      } else {
        EXPECT_LT(lf, 0) << "pattern " << p;
      }
    }
    for (int f = 0; f < 6; ++f)
      EXPECT_EQ(on_face[f], ExpectedFacePattern(f, pat)) << "pattern " << p << " face " << f;
    const int kFine[] = {0, 1, 3, 9};
    EXPECT_EQ(fine, kFine[static_cast<int>(mesh::KindOf(pat))]) << "pattern " << p;
  }
}

TEST(TemplatesTest, EveryTemplateHasAnEvenNumberOfLeafBoundaryQuads) {
  // In any hex mesh 6 * #hexes = 2 * #inner faces + #boundary faces, so a template's
  // quads on the leaf boundary are even in number. With the face patterns fixed by the
  // existing templates (1, 3, 7 or 9 quads for 0, 1, 2 or 4 marks), this decides which
  // face pattern a new template may put on a face with 3 marked corners ("L").
  for (int p = 0; p < 255; ++p) {
    uint8_t pat = static_cast<uint8_t>(p);
    if (!mesh::Admissible(pat)) continue;
    std::size_t quads = 0;
    for (int f = 0; f < 6; ++f) quads += ExpectedFacePattern(f, pat).size();
    EXPECT_EQ(quads % 2, 0u) << "pattern " << p;
  }
  // L3 (corners 0, 2, 3: the L on face z=0): the five other faces carry the existing
  // patterns and add up to an odd count, so the L pattern must have an odd number of
  // quads; "5 fine squares + 3 quads fanning to the free corner" (8) admits no L3.
  // F2 (faces x=0 and y=max, 0x99 | 0xcc): the four faces other than its two L faces add
  // up to an even count, so F2 allows any L pattern. kHexFaces order: -z +z -y +y +x -x.
  auto others = [](uint8_t marks, std::initializer_list<int> skip) {
    std::size_t n = 0;
    for (int f = 0; f < 6; ++f)
      if (std::find(skip.begin(), skip.end(), f) == skip.end())
        n += ExpectedFacePattern(f, marks).size();
    return n;
  };
  EXPECT_EQ(others(0x0d, {0}), 21u);     // 1 + 7 + 7 + 3 + 3: odd
  EXPECT_EQ(others(0xdd, {0, 1}), 32u);  // 9 + 9 + 7 + 7: even
}

TEST(TemplatesTest, MinimumScaledJacobianPerTemplate) {
  // The figures written in core/mesh/templates.h.
  const std::pair<uint8_t, double> kExpected[] = {{0x00, 1.0}, {0x01, 0.577}, {0x09, 0.485}, {0x0f, 0.480}};
  for (const auto& [pat, expected] : kExpected) {
    double worst = 2;
    for (const TemplateHex& h : mesh::TemplateElements(pat))
      worst = std::min(worst, quality::ScaledJacobian(Points(h)));
    EXPECT_NEAR(worst, expected, 5e-4) << mesh::TemplateName(mesh::KindOf(pat));
    std::printf("template %-5s elements %2zu  min SJ %.4f\n", mesh::TemplateName(mesh::KindOf(pat)),
                mesh::TemplateElements(pat).size(), worst);
  }
}

}  // namespace
}  // namespace hex
