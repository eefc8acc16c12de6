#include "core/smooth/topology.h"

#include <algorithm>
#include <array>
#include <cmath>

#include "core/geometry/vec3.h"
#include "core/mesh/hex_topology.h"
#include "core/quality/hex_quality.h"

namespace hex::smooth {
namespace {

using geometry::Cross;
using geometry::Dot;
using geometry::Length;
using geometry::Sub;
using geometry::Vec3;
using mesh::NodeKind;

Vec3 Pos(const HexMesh& m, uint32_t v) {
  return {m.positions[3 * v], m.positions[3 * v + 1], m.positions[3 * v + 2]};
}

double HexSj(const HexMesh& m, uint32_t h) {
  quality::HexPoints p;
  for (int i = 0; i < 8; ++i) p[i] = Pos(m, m.hexes[8 * h + i]);
  return quality::ScaledJacobian(p);
}

/** The feature curves a node lies on: its own curve, or every curve ending at its corner. */
struct CurveIndex {
  std::vector<std::vector<uint32_t>> corner_curves;  ///< per CV index
  std::vector<uint32_t> Curves(const mesh::NodeConstraints& c, uint32_t v) const {
    if (c.kind[v] == static_cast<uint8_t>(NodeKind::kCurve)) return {c.id[v]};
    if (c.kind[v] == static_cast<uint8_t>(NodeKind::kCorner) && c.id[v] < corner_curves.size())
      return corner_curves[c.id[v]];
    return {};
  }
};

CurveIndex BuildCurveIndex(const features::Features& f) {
  CurveIndex ci;
  ci.corner_curves.resize(f.corners.size());
  for (uint32_t cv = 0; cv + 1 < f.curve_offsets.size(); ++cv) {
    const uint32_t ends[2] = {f.curve_vertices[f.curve_offsets[cv]],
                              f.curve_vertices[f.curve_offsets[cv + 1] - 1]};
    for (uint32_t e : ends) {
      auto it = std::lower_bound(f.corners.begin(), f.corners.end(), e);
      if (it == f.corners.end() || *it != e) continue;
      auto& list = ci.corner_curves[it - f.corners.begin()];
      if (std::find(list.begin(), list.end(), cv) == list.end()) list.push_back(cv);
    }
  }
  return ci;
}

/** True when nodes share a curve. */
bool ShareCurve(const CurveIndex& ci, const mesh::NodeConstraints& c,
                std::initializer_list<uint32_t> nodes) {
  std::vector<uint32_t> common;
  bool first = true;
  for (uint32_t v : nodes) {
    std::vector<uint32_t> cs = ci.Curves(c, v);
    std::sort(cs.begin(), cs.end());
    if (first) common = cs;
    else {
      std::vector<uint32_t> both;
      std::set_intersection(common.begin(), common.end(), cs.begin(), cs.end(), std::back_inserter(both));
      common.swap(both);
    }
    first = false;
  }
  return !common.empty();
}

/** SF patch of a face: the id of its first surface node, or -1. */
int64_t FacePatch(const BoundaryFace& bf, const mesh::NodeConstraints& c) {
  for (uint32_t v : bf.nodes)
    if (c.kind[v] == static_cast<uint8_t>(NodeKind::kSurface)) return c.id[v];
  return -1;
}

/** Two faces' shared nodes (at most 4). */
int SharedNodes(const BoundaryFace& a, const BoundaryFace& b, uint32_t out[4]) {
  int n = 0;
  for (uint32_t u : a.nodes)
    for (uint32_t v : b.nodes)
      if (u == v) out[n++] = u;
  return n;
}

/** Unit vector (zero stays zero). */
Vec3 Unit(Vec3 v) {
  const double l = Length(v);
  return l > 0 ? Vec3{v[0] / l, v[1] / l, v[2] / l} : v;
}

}  // namespace

namespace {

std::vector<BoundaryFace> FacesUsedOnce(const HexMesh& m, const std::vector<uint8_t>* on) {
  std::vector<std::pair<std::array<uint32_t, 4>, uint32_t>> keys;
  if (!on) keys.reserve(6 * m.HexCount());
  for (uint32_t h = 0; h < m.HexCount(); ++h)
    for (int f = 0; f < 6; ++f) {
      std::array<uint32_t, 4> k;
      bool marked = true;
      for (int i = 0; i < 4; ++i) {
        k[i] = m.hexes[8 * h + mesh::kHexFaces[f][i]];
        marked = marked && (!on || (*on)[k[i]]);
      }
      if (!marked) continue;
      std::sort(k.begin(), k.end());
      keys.push_back({k, 6 * h + f});
    }
  std::sort(keys.begin(), keys.end());
  std::vector<BoundaryFace> out;
  for (std::size_t i = 0; i < keys.size();) {
    std::size_t j = i;
    while (j < keys.size() && keys[j].first == keys[i].first) ++j;
    if (j - i == 1) {
      BoundaryFace bf;
      bf.hex = keys[i].second / 6;
      bf.face = static_cast<uint8_t>(keys[i].second % 6);
      for (int k = 0; k < 4; ++k) bf.nodes[k] = m.hexes[8 * bf.hex + mesh::kHexFaces[bf.face][k]];
      out.push_back(bf);
    }
    i = j;
  }
  std::sort(out.begin(), out.end(), [](const BoundaryFace& a, const BoundaryFace& b) {
    return a.hex != b.hex ? a.hex < b.hex : a.face < b.face;
  });
  return out;
}

}  // namespace

std::vector<BoundaryFace> BoundaryFaces(const HexMesh& m) { return FacesUsedOnce(m, nullptr); }

std::vector<BoundaryFace> BoundaryFaces(const HexMesh& m, const std::vector<uint8_t>& on) {
  return FacesUsedOnce(m, &on);
}

FeatureDefects FindFeatureDefects(const HexMesh& m, const mesh::NodeConstraints& c,
                                  const features::Features& f, double max_sj) {
  FeatureDefects d;
  if (c.size() != m.NodeCount()) return d;
  const CurveIndex ci = BuildCurveIndex(f);
  const std::vector<BoundaryFace> faces = BoundaryFaces(m);
  for (std::size_t i = 0; i < faces.size();) {
    std::size_t j = i;
    while (j < faces.size() && faces[j].hex == faces[i].hex) ++j;
    const uint32_t h = faces[i].hex;
    if (HexSj(m, h) < max_sj) {
      bool wrap = false, three = false;
      for (std::size_t a = i; a < j; ++a) {
        for (std::size_t b = a + 1; b < j && !wrap; ++b) {
          uint32_t s[4];
          wrap = SharedNodes(faces[a], faces[b], s) == 2 && ShareCurve(ci, c, {s[0], s[1]});
        }
        const uint32_t* n = faces[a].nodes;
        for (int r = 0; r < 4 && !three; ++r)
          three = ShareCurve(ci, c, {n[r], n[(r + 1) % 4], n[(r + 2) % 4]});
      }
      if (wrap) d.wrap_hexes.push_back(h);
      if (three) d.three_on_curve_hexes.push_back(h);
      if (wrap || three) {
        for (std::size_t a = i; a < j; ++a) {
          const int64_t p = FacePatch(faces[a], c);
          if (p >= 0) {
            d.patches.push_back(static_cast<uint32_t>(p));
            break;
          }
        }
      }
    }
    i = j;
  }
  std::sort(d.patches.begin(), d.patches.end());
  d.patches.erase(std::unique(d.patches.begin(), d.patches.end()), d.patches.end());
  return d;
}

namespace {

/** Where the copy of region node v goes and which constraint it gets. */
void PlaceCopy(const HexMesh& m, const mesh::NodeConstraints& c,
               const std::vector<BoundaryFace>& faces, const std::vector<uint8_t>& in_region,
               const std::vector<uint32_t>& at, double depth, uint32_t v, Vec3* x,
               uint8_t* kind, uint32_t* id) {
  const Vec3 p = Pos(m, v);
  Vec3 inward{0, 0, 0}, along{0, 0, 0};
  double len = 0;
  int edges = 0, outside = 0;
  *kind = static_cast<uint8_t>(NodeKind::kFree);
  *id = 0;
  for (uint32_t fi : at) {
    const BoundaryFace& bf = faces[fi];
    const Vec3 a = Pos(m, bf.nodes[0]), b = Pos(m, bf.nodes[1]), cc = Pos(m, bf.nodes[2]),
               d = Pos(m, bf.nodes[3]);
    if (in_region[fi]) {
      const Vec3 n = Cross(Sub(cc, a), Sub(d, b));
      inward = Sub(inward, Unit(n));
      for (int k = 0; k < 4; ++k)
        if (bf.nodes[k] == v) {
          len += Length(Sub(Pos(m, bf.nodes[(k + 1) % 4]), p)) + Length(Sub(Pos(m, bf.nodes[(k + 3) % 4]), p));
          edges += 2;
        }
    } else {
      const Vec3 centre = {(a[0] + b[0] + cc[0] + d[0]) / 4, (a[1] + b[1] + cc[1] + d[1]) / 4,
                           (a[2] + b[2] + cc[2] + d[2]) / 4};
      along = geometry::Vec3{along[0] + centre[0] - p[0], along[1] + centre[1] - p[1],
                             along[2] + centre[2] - p[2]};
      ++outside;
      const int64_t patch = FacePatch(bf, c);
      if (patch >= 0 && *kind == static_cast<uint8_t>(NodeKind::kFree)) {
        *kind = static_cast<uint8_t>(NodeKind::kSurface);
        *id = static_cast<uint32_t>(patch);
      }
    }
  }
  const Vec3 dir = Unit(outside ? along : inward);
  const double step = depth * (edges ? len / edges : 0);
  *x = {p[0] + step * dir[0], p[1] + step * dir[1], p[2] + step * dir[2]};
}

}  // namespace

PillowResult PillowBoundary(const HexMesh& m, const mesh::NodeConstraints& c,
                            const std::vector<uint32_t>& region, double depth) {
  PillowResult r;
  const std::vector<BoundaryFace> faces = BoundaryFaces(m);
  if (c.size() != m.NodeCount()) {
    r.status = Status::kInvalidOption;
    r.message = "pillow: constraint table size differs from the node count";
    return r;
  }
  std::vector<uint8_t> in_region(faces.size(), 0);
  for (uint32_t fi : region) {
    if (fi >= faces.size()) {
      r.status = Status::kInvalidOption;
      r.message = "pillow: face " + std::to_string(fi) + " of " + std::to_string(faces.size());
      return r;
    }
    in_region[fi] = 1;
  }
  const std::size_t n = m.NodeCount();
  std::vector<std::vector<uint32_t>> at(n);  // boundary faces at each node
  for (uint32_t fi = 0; fi < faces.size(); ++fi)
    for (uint32_t v : faces[fi].nodes) at[v].push_back(fi);
  std::vector<uint32_t> copy(n, UINT32_MAX);
  r.mesh = m;
  r.constraints = c;
  for (uint32_t v = 0; v < n; ++v) {
    bool used = false;
    for (uint32_t fi : at[v]) used = used || in_region[fi];
    if (!used) continue;
    Vec3 x;
    uint8_t kind;
    uint32_t id;
    PlaceCopy(m, c, faces, in_region, at[v], depth, v, &x, &kind, &id);
    copy[v] = static_cast<uint32_t>(r.mesh.NodeCount());
    r.mesh.positions.insert(r.mesh.positions.end(), x.begin(), x.end());
    r.constraints.kind.push_back(kind);
    r.constraints.id.push_back(id);
    ++r.added_nodes;
  }
  for (uint32_t& v : r.mesh.hexes)
    if (copy[v] != UINT32_MAX) v = copy[v];
  for (uint32_t fi = 0; fi < faces.size(); ++fi) {
    if (!in_region[fi]) continue;
    const BoundaryFace& bf = faces[fi];
    for (int k = 0; k < 4; ++k) r.mesh.hexes.push_back(copy[bf.nodes[k]]);
    for (int k = 0; k < 4; ++k) r.mesh.hexes.push_back(bf.nodes[k]);
    if (!m.level.empty()) r.mesh.level.push_back(m.level[bf.hex]);
    if (!m.origin.empty()) r.mesh.origin.push_back(static_cast<uint8_t>(HexOrigin::kBuffer));
    if (!m.templ.empty()) r.mesh.templ.push_back(m.templ[bf.hex]);
    ++r.added_hexes;
  }
  r.mesh.quality.clear();
  return r;
}

namespace {

/** The boundary face of h with three consecutive nodes on one curve and the fourth on a
 *  patch, when h has exactly one boundary face: (face index into faces, patch); else -1. */
std::pair<int64_t, int64_t> SplittableFace(const std::vector<BoundaryFace>& faces, std::size_t i,
                                           std::size_t j, const CurveIndex& ci,
                                           const mesh::NodeConstraints& c) {
  if (j - i != 1) return {-1, -1};
  const uint32_t* n = faces[i].nodes;
  for (int r = 0; r < 4; ++r) {
    const uint32_t fourth = n[(r + 3) % 4];
    if (c.kind[fourth] != static_cast<uint8_t>(NodeKind::kSurface)) continue;
    if (ShareCurve(ci, c, {n[r], n[(r + 1) % 4], n[(r + 2) % 4]}))
      return {static_cast<int64_t>(i), static_cast<int64_t>(c.id[fourth])};
  }
  return {-1, -1};
}

/** Signed volume sign of the hex `h` (corner indices into `y`) from the sum of its corner
 * determinants. */
bool PositiveHex(const std::array<Vec3, 16>& y, const std::array<int, 8>& h) {
  double s = 0;
  for (int k = 0; k < 8; ++k) {
    const int* nb = mesh::kCornerNeighbors[k];
    const Vec3& p = y[h[k]];
    s += Dot(Sub(y[h[nb[0]]], p), Cross(Sub(y[h[nb[1]]], p), Sub(y[h[nb[2]]], p)));
  }
  return s > 0;
}

double SplitSj(const std::array<Vec3, 16>& y, const std::array<int, 8>& h) {
  quality::HexPoints p;
  for (int k = 0; k < 8; ++k) p[k] = y[h[k]];
  return quality::ScaledJacobian(p);
}

/** A split whose worst part is at or below this is not made. */
constexpr double kSplitMinSj = 1e-3;
constexpr double kHuge = 1e300;

}  // namespace

PillowResult SplitThreeOnCurve(const HexMesh& m, const mesh::NodeConstraints& c,
                               const features::Features& f, const std::vector<uint32_t>& hexes,
                               double shrink) {
  PillowResult r;
  if (c.size() != m.NodeCount()) {
    r.status = Status::kInvalidOption;
    r.message = "split: constraint table size differs from the node count";
    return r;
  }
  const CurveIndex ci = BuildCurveIndex(f);
  const std::vector<BoundaryFace> faces = BoundaryFaces(m);
  std::vector<uint8_t> wanted(m.HexCount(), 0);
  for (uint32_t h : hexes)
    if (h < m.HexCount()) wanted[h] = 1;
  r.mesh = m;
  r.constraints = c;
  r.mesh.quality.clear();
  auto add_node = [&](const Vec3& x, NodeKind kind, uint32_t id) {
    const uint32_t v = static_cast<uint32_t>(r.mesh.NodeCount());
    r.mesh.positions.insert(r.mesh.positions.end(), x.begin(), x.end());
    r.constraints.kind.push_back(static_cast<uint8_t>(kind));
    r.constraints.id.push_back(id);
    ++r.added_nodes;
    return v;
  };
  for (std::size_t i = 0; i < faces.size();) {
    std::size_t j = i;
    while (j < faces.size() && faces[j].hex == faces[i].hex) ++j;
    const uint32_t h = faces[i].hex;
    const auto [fi, patch] = wanted[h] ? SplittableFace(faces, i, j, ci, c) : std::pair<int64_t, int64_t>{-1, -1};
    i = j;
    if (fi < 0) continue;
    const int bface = faces[fi].face;
    std::array<uint32_t, 8> old{};
    std::array<Vec3, 8> x{};
    for (int k = 0; k < 8; ++k) old[k] = m.hexes[8 * h + k], x[k] = Pos(m, old[k]);
    Vec3 centre{0, 0, 0}, fcentre{0, 0, 0};
    for (int k = 0; k < 8; ++k)
      for (int a = 0; a < 3; ++a) centre[a] += x[k][a] / 8;
    bool on_face[8] = {};
    for (int k = 0; k < 4; ++k) {
      on_face[mesh::kHexFaces[bface][k]] = true;
      for (int a = 0; a < 3; ++a) fcentre[a] += x[mesh::kHexFaces[bface][k]][a] / 4;
    }
    // The copies at `t` of the way to the centres, and the six hexes they make (corners 0-7
    // of the shrunk hex are 0-7 of `y`, the old corners 8-15), each oriented positively.
    std::array<Vec3, 16> y{};
    std::array<std::array<int, 8>, 6> split{};
    auto place = [&](double t) {
      for (int k = 0; k < 8; ++k) {
        const Vec3& to = on_face[k] ? fcentre : centre;
        for (int a = 0; a < 3; ++a) y[k][a] = x[k][a] + t * (to[a] - x[k][a]);
        y[k + 8] = x[k];
      }
      double worst = kHuge;
      for (int fc = 0; fc < 6; ++fc) {
        std::array<int, 8>& nh = split[fc];
        for (int k = 0; k < 8; ++k) nh[k] = fc == bface ? k : mesh::kHexFaces[fc][k % 4] + (k < 4 ? 0 : 8);
        if (fc != bface && !PositiveHex(y, nh))
          for (int k = 0; k < 4; ++k) std::swap(nh[k], nh[k + 4]);
        worst = std::min(worst, SplitSj(y, nh));
      }
      return worst;
    };
    // The given shrink first; a hex whose six parts would not all be positive tries others
    // and is left alone when none works (the smoothing after cannot untangle a bad start).
    double best_t = shrink, best = place(shrink);
    for (double t : {0.25, 0.55, 0.15, 0.7})
      if (best <= kSplitMinSj) {
        const double q = place(t);
        if (q > best) best = q, best_t = t;
      }
    if (!(best > kSplitMinSj)) {
      ++r.skipped_hexes;
      continue;
    }
    place(best_t);
    std::array<uint32_t, 16> id{};
    for (int k = 0; k < 8; ++k) {
      id[k] = on_face[k] ? add_node(y[k], NodeKind::kSurface, static_cast<uint32_t>(patch))
                         : add_node(y[k], NodeKind::kFree, 0);
      id[k + 8] = old[k];
    }
    for (int fc = 0; fc < 6; ++fc) {
      if (fc == bface) {
        for (int k = 0; k < 8; ++k) r.mesh.hexes[8 * h + k] = id[k];
        continue;
      }
      for (int k : split[fc]) r.mesh.hexes.push_back(id[k]);
      if (!m.level.empty()) r.mesh.level.push_back(m.level[h]);
      if (!m.origin.empty()) r.mesh.origin.push_back(m.origin[h]);
      if (!m.templ.empty()) r.mesh.templ.push_back(m.templ[h]);
      ++r.added_hexes;
    }
  }
  return r;
}

}  // namespace hex::smooth
