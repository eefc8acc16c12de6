// The canonical templates and the symmetry machinery (see templates.h for the convention,
// the face patterns and the closure rule).
#include "core/mesh/templates.h"

#include <bit>

#include "core/mesh/hex_topology.h"

namespace hex::mesh {
namespace {

using P3 = std::array<int, 3>;
using Quad = std::array<P3, 4>;

constexpr int kU = kTemplateUnits;  // leaf edge
constexpr int kT = kU / 3;          // a third: the fine cube's edge
/// Depth of the inner nodes of the "3 to 1" strip of an edge face pattern, from the
/// marked edge: 2.25 thirds (Schneiders' placement).
constexpr int kDepth = 9;
/// Height of the four inner nodes of the face template's transition block: 1.5 thirds,
/// the best worst corner of 1.25, 1.5, 1.75 and 2 thirds (0.424, 0.480, 0.358, < 0.3).
constexpr int kInner = 6;

constexpr uint8_t kNodeMarks = 0x01;  // corner 0
constexpr uint8_t kEdgeMarks = 0x09;  // corners 0, 3: the edge x = 0, z = 0 along y
constexpr uint8_t kFaceMarks = 0x0f;  // corners 0-3: the face z = 0

/** Sum of the 8 corner determinants (in template units): its sign is the orientation. */
long long OrientationSum(const std::array<P3, 8>& p) {
  long long s = 0;
  for (int c = 0; c < 8; ++c) {
    long long e[3][3];
    for (int k = 0; k < 3; ++k)
      for (int a = 0; a < 3; ++a) e[k][a] = p[kCornerNeighbors[c][k]][a] - p[c][a];
    s += e[0][0] * (e[1][1] * e[2][2] - e[1][2] * e[2][1]) -
         e[0][1] * (e[1][0] * e[2][2] - e[1][2] * e[2][0]) +
         e[0][2] * (e[1][0] * e[2][1] - e[1][1] * e[2][0]);
  }
  return s;
}

/** A hex from its bottom quad and the top quad above it (top[i] over bottom[i]),
 *  reordered if needed so that it is positively oriented. */
TemplateHex Hex(const Quad& bottom, const Quad& top, bool fine = false) {
  TemplateHex h;
  for (int i = 0; i < 4; ++i) h.p[i] = bottom[i], h.p[i + 4] = top[i];
  if (OrientationSum(h.p) < 0) {
    constexpr int kMirror[8] = {0, 3, 2, 1, 4, 7, 6, 5};
    std::array<P3, 8> q = h.p;
    for (int i = 0; i < 8; ++i) h.p[i] = q[kMirror[i]];
  }
  h.fine = fine;
  return h;
}

/** The axis-aligned box [lo, hi] as a hex. */
TemplateHex Box(P3 lo, P3 hi, bool fine) {
  Quad b, t;
  for (int i = 0; i < 4; ++i) {
    const int* c = kHexCorner[i];
    b[i] = {c[0] ? hi[0] : lo[0], c[1] ? hi[1] : lo[1], lo[2]};
    t[i] = {b[i][0], b[i][1], hi[2]};
  }
  return Hex(b, t, fine);
}

/** A quad given in (x, z) coordinates, placed at y. */
Quad AtY(std::array<std::array<int, 2>, 4> xz, int y) {
  Quad q;
  for (int i = 0; i < 4; ++i) q[i] = {xz[i][0], y, xz[i][1]};
  return q;
}

std::vector<TemplateHex> NodeTemplate() {
  const int t = kT, u = kU;
  return {Box({0, 0, 0}, {t, t, t}, true),
          Hex({P3{t, 0, 0}, {u, 0, 0}, {u, u, 0}, {t, t, 0}},
              {P3{t, 0, t}, {u, 0, u}, {u, u, u}, {t, t, t}}),
          Hex({P3{0, t, 0}, {t, t, 0}, {u, u, 0}, {0, u, 0}},
              {P3{0, t, t}, {t, t, t}, {u, u, u}, {0, u, u}}),
          Hex({P3{0, 0, t}, {t, 0, t}, {t, t, t}, {0, t, t}},
              {P3{0, 0, u}, {u, 0, u}, {u, u, u}, {0, u, u}})};
}

/** Marked edge x = 0, z = 0 along y: the cross-section is the node pattern shrunk to the
 *  strip depth in the middle third, widening to the full node pattern on the end faces;
 *  two caps close it against the faces x = 12 and z = 12. */
std::vector<TemplateHex> EdgeTemplate() {
  const int t = kT, u = kU, d = kDepth;
  std::vector<TemplateHex> h;
  for (int j = 0; j < 3; ++j) h.push_back(Box({0, j * t, 0}, {t, (j + 1) * t, t}, true));
  const std::array<std::array<int, 2>, 4> inner_x = {{{t, 0}, {d, 0}, {d, d}, {t, t}}};
  const std::array<std::array<int, 2>, 4> inner_z = {{{0, t}, {t, t}, {d, d}, {0, d}}};
  const std::array<std::array<int, 2>, 4> outer_x = {{{t, 0}, {u, 0}, {u, u}, {t, t}}};
  const std::array<std::array<int, 2>, 4> outer_z = {{{0, t}, {t, t}, {u, u}, {0, u}}};
  h.push_back(Hex(AtY(inner_x, t), AtY(inner_x, 2 * t)));
  h.push_back(Hex(AtY(inner_z, t), AtY(inner_z, 2 * t)));
  h.push_back(Hex(AtY(outer_x, 0), AtY(inner_x, t)));
  h.push_back(Hex(AtY(outer_z, 0), AtY(inner_z, t)));
  h.push_back(Hex(AtY(outer_x, u), AtY(inner_x, 2 * t)));
  h.push_back(Hex(AtY(outer_z, u), AtY(inner_z, 2 * t)));
  h.push_back(Hex({P3{u, 0, 0}, {u, u, 0}, {u, u, u}, {u, 0, u}},
                  {P3{d, t, 0}, {d, 2 * t, 0}, {d, 2 * t, d}, {d, t, d}}));
  h.push_back(Hex({P3{0, 0, u}, {u, 0, u}, {u, u, u}, {0, u, u}},
                  {P3{0, t, d}, {d, t, d}, {d, 2 * t, d}, {0, 2 * t, d}}));
  return h;
}

/** Marked face z = 0: the fine layer, then a "3 x 3 to 1" block. Its first layer has one
 *  hex over each fine square, reaching up to nodes P(i, j): the top corners at the cell's
 *  corners, the strip nodes on the side faces, four inner nodes in the middle. Four hexes
 *  close it: one along each of the sides y = 0 and y = 12, one between them, and one
 *  under the top face. */
std::vector<TemplateHex> FaceTemplate() {
  const int t = kT, u = kU;
  std::vector<TemplateHex> h;
  for (int j = 0; j < 3; ++j)
    for (int i = 0; i < 3; ++i)
      h.push_back(Box({i * t, j * t, 0}, {(i + 1) * t, (j + 1) * t, t}, true));
  auto P = [&](int i, int j) {
    bool bi = i == 0 || i == 3, bj = j == 0 || j == 3;
    int z = bi && bj ? u : (bi || bj ? kDepth : kInner);
    return P3{i * t, j * t, z};
  };
  for (int j = 0; j < 3; ++j)
    for (int i = 0; i < 3; ++i)
      h.push_back(Hex({P3{i * t, j * t, t}, {(i + 1) * t, j * t, t},
                       {(i + 1) * t, (j + 1) * t, t}, {i * t, (j + 1) * t, t}},
                      {P(i, j), P(i + 1, j), P(i + 1, j + 1), P(i, j + 1)}));
  h.push_back(Hex({P(0, 1), P(1, 1), P(2, 1), P(3, 1)}, {P(0, 0), P(1, 0), P(2, 0), P(3, 0)}));
  h.push_back(Hex({P(0, 2), P(1, 2), P(2, 2), P(3, 2)}, {P(0, 3), P(1, 3), P(2, 3), P(3, 3)}));
  h.push_back(Hex({P(0, 1), P(1, 1), P(2, 1), P(3, 1)}, {P(0, 2), P(1, 2), P(2, 2), P(3, 2)}));
  h.push_back(Hex({P(0, 1), P(3, 1), P(3, 2), P(0, 2)}, {P(0, 0), P(3, 0), P(3, 3), P(0, 3)}));
  return h;
}

/** A cube symmetry: axis a of the image reads axis perm[a] of the source, flipped when
 *  flip[a]. Index = 8 * permutation + flip bits. */
struct Symmetry {
  std::array<int, 3> perm{};
  std::array<bool, 3> flip{};
};

Symmetry SymmetryAt(int index) {
  static constexpr int kPerms[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2},
                                       {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
  Symmetry s;
  for (int a = 0; a < 3; ++a) {
    s.perm[a] = kPerms[index / 8][a];
    s.flip[a] = (index >> a) & 1;
  }
  return s;
}

P3 Apply(const Symmetry& s, const P3& q, int extent) {
  P3 r;
  for (int a = 0; a < 3; ++a) r[a] = s.flip[a] ? extent - q[s.perm[a]] : q[s.perm[a]];
  return r;
}

int CornerIndex(const P3& c01) {
  for (int k = 0; k < 8; ++k)
    if (kHexCorner[k][0] == c01[0] && kHexCorner[k][1] == c01[1] && kHexCorner[k][2] == c01[2])
      return k;
  return -1;
}

uint8_t ApplyToMarks(const Symmetry& s, uint8_t marks) {
  uint8_t out = 0;
  for (int k = 0; k < 8; ++k)
    if ((marks >> k) & 1) {
      P3 c = {kHexCorner[k][0], kHexCorner[k][1], kHexCorner[k][2]};
      out |= static_cast<uint8_t>(1u << CornerIndex(Apply(s, c, 1)));
    }
  return out;
}

std::vector<TemplateHex> Transform(const std::vector<TemplateHex>& in, const Symmetry& s) {
  std::vector<TemplateHex> out;
  for (const TemplateHex& h : in) {
    Quad b, t;
    for (int i = 0; i < 4; ++i) b[i] = Apply(s, h.p[i], kU), t[i] = Apply(s, h.p[i + 4], kU);
    out.push_back(Hex(b, t, h.fine));
  }
  return out;
}

struct Table {
  std::array<std::vector<TemplateHex>, 256> elements;
  std::array<int, 256> symmetry;
};

const Table& Templates() {
  static const Table kTable = [] {
    Table t;
    t.symmetry.fill(-1);
    t.elements[0] = {Box({0, 0, 0}, {kU, kU, kU}, false)};
    t.symmetry[0] = 0;
    const std::pair<uint8_t, std::vector<TemplateHex>> canon[] = {
        {kNodeMarks, NodeTemplate()}, {kEdgeMarks, EdgeTemplate()}, {kFaceMarks, FaceTemplate()}};
    for (const auto& [marks, hexes] : canon)
      for (int s = 0; s < 48; ++s) {
        uint8_t p = ApplyToMarks(SymmetryAt(s), marks);
        if (t.symmetry[p] >= 0) continue;
        t.symmetry[p] = s;
        t.elements[p] = Transform(hexes, SymmetryAt(s));
      }
    return t;
  }();
  return kTable;
}

/** Faces of the cube as corner bit masks. */
constexpr uint8_t kFaceMask[6] = {0x0f, 0xf0, 0x33, 0xcc, 0x66, 0x99};

}  // namespace

const char* TemplateName(TemplateKind k) {
  static const char* const kNames[kTemplateKinds] = {"zero", "node", "edge", "face", "all"};
  return kNames[static_cast<int>(k)];
}

bool Admissible(uint8_t pattern) { return pattern == 255 || Templates().symmetry[pattern] >= 0; }

TemplateKind KindOf(uint8_t pattern) {
  switch (std::popcount(pattern)) {
    case 0: return TemplateKind::kZero;
    case 1: return TemplateKind::kNode;
    case 2: return TemplateKind::kEdge;
    case 4: return TemplateKind::kFace;
    default: return TemplateKind::kAll;
  }
}

uint8_t ClosePattern(uint8_t pattern) {
  if (Admissible(pattern)) return pattern;
  for (uint8_t f : kFaceMask)
    if ((pattern & ~f) == 0) return f;
  return 255;
}

const std::vector<TemplateHex>& TemplateElements(uint8_t pattern) {
  static const std::vector<TemplateHex> kNone;
  const Table& t = Templates();
  return t.symmetry[pattern] >= 0 ? t.elements[pattern] : kNone;
}

int TemplateSymmetry(uint8_t pattern) { return Templates().symmetry[pattern]; }

}  // namespace hex::mesh
