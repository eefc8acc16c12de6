#include "core/mesh/mesh_stats.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <numeric>
#include <string>
#include <vector>

#include "core/mesh/hex_topology.h"

namespace hex::mesh {
namespace {

using Vec3 = std::array<double, 3>;

/** Union-find over hex ids with path halving. */
struct Sets {
  std::vector<uint32_t> parent;
  explicit Sets(std::size_t n) : parent(n) { std::iota(parent.begin(), parent.end(), 0u); }
  uint32_t Find(uint32_t x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  }
  void Union(uint32_t a, uint32_t b) {
    a = Find(a);
    b = Find(b);
    if (a != b) parent[std::max(a, b)] = std::min(a, b);
  }
};

/** Node -> hexes incidence in compressed rows: hexes of node v are at[start[v]..start[v+1]). */
struct Incidence {
  std::vector<uint32_t> start, at;
};

Incidence NodeHexes(const HexMesh& m) {
  Incidence inc;
  inc.start.assign(m.NodeCount() + 1, 0);
  for (uint32_t v : m.hexes) ++inc.start[v + 1];
  for (std::size_t v = 1; v < inc.start.size(); ++v) inc.start[v] += inc.start[v - 1];
  inc.at.resize(m.hexes.size());
  std::vector<uint32_t> fill(inc.start.begin(), inc.start.end() - 1);
  for (std::size_t i = 0; i < m.hexes.size(); ++i) inc.at[fill[m.hexes[i]]++] = static_cast<uint32_t>(i / 8);
  return inc;
}

/** True when hex g has every node in face[0..3]. */
bool HasNodes(const HexMesh& m, uint32_t g, const uint32_t* face) {
  const uint32_t* h = &m.hexes[8 * static_cast<std::size_t>(g)];
  for (int k = 0; k < 4; ++k)
    if (std::find(h, h + 8, face[k]) == h + 8) return false;
  return true;
}

Vec3 Node(const HexMesh& m, uint32_t v) {
  return {m.positions[3 * v], m.positions[3 * v + 1], m.positions[3 * v + 2]};
}

/** Signed volume of the tetrahedron (a, b, c, d). */
double Tet(const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& d) {
  const Vec3 u{b[0] - a[0], b[1] - a[1], b[2] - a[2]}, v{c[0] - a[0], c[1] - a[1], c[2] - a[2]},
      w{d[0] - a[0], d[1] - a[1], d[2] - a[2]};
  return (u[0] * (v[1] * w[2] - v[2] * w[1]) - u[1] * (v[0] * w[2] - v[2] * w[0]) +
          u[2] * (v[0] * w[1] - v[1] * w[0])) / 6.0;
}

/** Volume of one hex: 4 tetrahedra per face, from each face edge to the face and hex centroids. */
double OneHex(const HexMesh& m, std::size_t h) {
  std::array<Vec3, 8> p;
  Vec3 c{0, 0, 0};
  for (int i = 0; i < 8; ++i) {
    p[i] = Node(m, m.hexes[8 * h + i]);
    for (int d = 0; d < 3; ++d) c[d] += p[i][d] / 8;
  }
  double vol = 0;
  for (const auto& f : kHexFaces) {
    Vec3 fc{0, 0, 0};
    for (int k = 0; k < 4; ++k)
      for (int d = 0; d < 3; ++d) fc[d] += p[f[k]][d] / 4;
    // kHexFaces winds counter-clockwise seen from outside, so (c, fc, a, b) is positive.
    for (int k = 0; k < 4; ++k) vol += Tet(c, fc, p[f[k]], p[f[(k + 1) % 4]]);
  }
  return vol;
}

}  // namespace

std::size_t ComponentCount(const HexMesh& m) {
  const std::size_t n = m.HexCount();
  if (n == 0) return 0;
  const Incidence inc = NodeHexes(m);
  Sets sets(n);
  for (uint32_t h = 0; h < n; ++h) {
    for (const auto& f : kHexFaces) {
      uint32_t face[4];
      for (int k = 0; k < 4; ++k) face[k] = m.hexes[8 * static_cast<std::size_t>(h) + f[k]];
      const uint32_t v = *std::min_element(face, face + 4);
      for (uint32_t i = inc.start[v]; i < inc.start[v + 1]; ++i) {
        const uint32_t g = inc.at[i];
        if (g > h && HasNodes(m, g, face)) sets.Union(h, g);
      }
    }
  }
  std::size_t roots = 0;
  for (uint32_t h = 0; h < n; ++h) roots += sets.Find(h) == h ? 1 : 0;
  return roots;
}

double HexVolume(const HexMesh& m) {
  double sum = 0;
  for (std::size_t h = 0; h < m.HexCount(); ++h) sum += OneHex(m, h);
  return sum;
}

std::size_t BodyCount(const Surface& s) {
  const std::size_t nt = s.TriangleCount();
  if (nt == 0) return 0;
  std::size_t shells = 0;
  for (uint32_t id : s.shell) shells = std::max<std::size_t>(shells, id + 1);
  std::vector<double> volume(std::max<std::size_t>(shells, 1), 0.0);
  const Vec3 o{0, 0, 0};
  for (std::size_t t = 0; t < nt; ++t) {
    Vec3 p[3];
    for (int k = 0; k < 3; ++k) {
      const uint32_t v = s.triangles[3 * t + k];
      p[k] = {s.positions[3 * v], s.positions[3 * v + 1], s.positions[3 * v + 2]};
    }
    volume[s.shell.empty() ? 0 : s.shell[t]] += Tet(o, p[0], p[1], p[2]);
  }
  std::size_t bodies = 0;
  for (double v : volume) bodies += v > 0 ? 1 : 0;
  return std::max<std::size_t>(bodies, 1);
}

CoreStats MeasureCore(const HexMesh& core, const Surface& surface, double solid_volume) {
  CoreStats c;
  c.pieces = ComponentCount(core);
  c.bodies = BodyCount(surface);
  c.volume_fraction = solid_volume > 0 ? HexVolume(core) / solid_volume : 0;
  return c;
}

bool Fragmented(const CoreStats& c) {
  return c.pieces > c.bodies || c.volume_fraction < kMinVolumeFraction;
}

Warning FragmentationWarning(const CoreStats& c, std::size_t open_edges) {
  const int percent = static_cast<int>(std::lround(100 * c.volume_fraction));
  std::string m = "the core mesh is " + std::to_string(c.pieces) +
                  (c.pieces == 1 ? " piece" : " separate pieces") + " for " +
                  std::to_string(c.bodies) + (c.bodies == 1 ? " body" : " bodies") +
                  " and fills " + std::to_string(percent) +
                  "% of the solid's volume: parts thinner than about two cells were lost. "
                  "Use finer cells: raise --max-level or give a smaller --size (and raise "
                  "--max-cells if a max_cells warning says the budget stopped refinement)";
  if (open_edges > 0) {
    m += "; the surface is open (" + std::to_string(open_edges) +
         " open edges), so its inside is uncertain: close its holes";
  }
  return {"core_fragmented", m};
}

std::string OpenSurfaceRejection(const CoreStats& c, std::size_t open_edges) {
  const int percent = static_cast<int>(std::lround(100 * c.volume_fraction));
  return "the surface is open (" + std::to_string(open_edges) +
         " open edges) and its inside cannot be decided: the cells where the generalised "
         "winding number says \"inside\" form " + std::to_string(c.pieces) +
         (c.pieces == 1 ? " piece" : " scattered pieces") + " holding " +
         std::to_string(percent) +
         "% of the volume the surface encloses, so the holes are too large to see "
         "through. Close the holes (fill them in a mesh editor) and mesh again";
}

}  // namespace hex::mesh
