#include "core/mesh/core_mesh.h"

#include <algorithm>
#include <cmath>
#include <array>
#include <deque>

#include "core/mesh/hex_topology.h"

namespace hex::mesh {
namespace {

/** Distance to the surface, relative to the cell edge, below which a grid point counts as
 *  on the surface. */
constexpr double kOnSurface = 1e-6;

/** A uniform lattice of n[0] x n[1] x n[2] cells of edge h from origin. */
struct Lattice {
  std::array<int64_t, 3> n{};
  std::array<double, 3> origin{};
  double h = 1;
  int level = 0;
  int64_t CellCount() const { return n[0] * n[1] * n[2]; }
  int64_t NodeCount() const { return (n[0] + 1) * (n[1] + 1) * (n[2] + 1); }
  int64_t Cell(int64_t i, int64_t j, int64_t k) const { return i + n[0] * (j + n[1] * k); }
  int64_t Node(int64_t i, int64_t j, int64_t k) const {
    return i + (n[0] + 1) * (j + (n[1] + 1) * k);
  }
  geometry::Vec3 NodePoint(int64_t i, int64_t j, int64_t k) const {
    return {origin[0] + i * h, origin[1] + j * h, origin[2] + k * h};
  }
};

/** Uniform lattice of a grid whose leaves all have one level and fill the box. */
bool UniformLattice(const grid::Grid& g, Lattice* lat, std::string* message) {
  if (g.cells.empty()) {
    *message = "the grid has no cells";
    return false;
  }
  int level = g.cells.front().level;
  for (const grid::GridCell& c : g.cells) {
    if (c.level != level) {
      *message =
          "mixed-level (adaptive) grids need the 3-refinement transition templates, which "
          "this build does not have yet";
      return false;
    }
  }
  int64_t f = 1;
  for (int l = 0; l < level; ++l) f *= 3;
  for (int a = 0; a < 3; ++a) lat->n[a] = g.dims[a] * f;
  if (static_cast<int64_t>(g.cells.size()) != lat->CellCount()) {
    *message = "uniform grid does not fill its box";
    return false;
  }
  lat->origin = g.origin;
  lat->h = g.CellSize(level);
  lat->level = level;
  return true;
}

/** Lattice node ids of the 8 corners of cell (i,j,k), VTK order. */
std::array<int64_t, 8> CellNodes(const Lattice& lat, int64_t i, int64_t j, int64_t k) {
  std::array<int64_t, 8> v;
  for (int c = 0; c < 8; ++c)
    v[c] = lat.Node(i + kHexCorner[c][0], j + kHexCorner[c][1], k + kHexCorner[c][2]);
  return v;
}

/** Hex mesh of the cells with keep[c] != 0, nodes renumbered in first-use order. */
HexMesh CellsToMesh(const Lattice& lat, const std::vector<uint8_t>& keep, HexOrigin origin) {
  HexMesh m;
  std::vector<int64_t> new_id(static_cast<std::size_t>(lat.NodeCount()), -1);
  std::vector<std::array<int64_t, 3>> node_ijk;
  for (int64_t k = 0; k < lat.n[2]; ++k)
    for (int64_t j = 0; j < lat.n[1]; ++j)
      for (int64_t i = 0; i < lat.n[0]; ++i) {
        if (!keep[lat.Cell(i, j, k)]) continue;
        for (int c = 0; c < 8; ++c) {
          int64_t ii = i + kHexCorner[c][0], jj = j + kHexCorner[c][1],
                  kk = k + kHexCorner[c][2];
          int64_t& id = new_id[lat.Node(ii, jj, kk)];
          if (id < 0) {
            id = static_cast<int64_t>(node_ijk.size());
            node_ijk.push_back({ii, jj, kk});
          }
          m.hexes.push_back(static_cast<uint32_t>(id));
        }
      }
  m.positions.reserve(node_ijk.size() * 3);
  for (const auto& p : node_ijk) {
    geometry::Vec3 x = lat.NodePoint(p[0], p[1], p[2]);
    m.positions.insert(m.positions.end(), x.begin(), x.end());
  }
  m.level.assign(m.HexCount(), static_cast<uint8_t>(lat.level));
  m.origin.assign(m.HexCount(), static_cast<uint8_t>(origin));
  return m;
}

/** ok[mask]: in a 2x2x2 block (bit = dx + 2dy + 4dz), both the kept and the empty cells
 *  are face-connected, i.e. the boundary surface is a 2-manifold at the shared vertex. */
std::array<bool, 256> ManifoldVertexTable() {
  std::array<bool, 256> ok{};
  auto connected = [](int set) {
    if (set == 0) return true;
    int seen = set & -set, grow = seen;
    while (grow) {
      int next = 0;
      for (int b = 0; b < 8; ++b) {
        if (!(grow >> b & 1)) continue;
        for (int bit : {1, 2, 4}) {
          int nb = b ^ bit;
          if ((set >> nb & 1) && !(seen >> nb & 1)) next |= 1 << nb;
        }
      }
      seen |= next;
      grow = next;
    }
    return seen == set;
  };
  for (int m = 0; m < 256; ++m) ok[m] = connected(m) && connected(~m & 255);
  return ok;
}

/** Removes kept cells until every lattice vertex is manifold; returns how many. */
std::size_t MakeManifold(const Lattice& lat, std::vector<uint8_t>* keep) {
  static const std::array<bool, 256> kOk = ManifoldVertexTable();
  auto kept = [&](int64_t i, int64_t j, int64_t k) {
    if (i < 0 || j < 0 || k < 0 || i >= lat.n[0] || j >= lat.n[1] || k >= lat.n[2])
      return false;
    return (*keep)[lat.Cell(i, j, k)] != 0;
  };
  auto mask_at = [&](int64_t i, int64_t j, int64_t k) {  // vertex (i,j,k)
    int m = 0;
    for (int b = 0; b < 8; ++b)
      if (kept(i - 1 + (b & 1), j - 1 + (b >> 1 & 1), k - 1 + (b >> 2 & 1))) m |= 1 << b;
    return m;
  };
  auto face_neighbors = [&](int64_t i, int64_t j, int64_t k) {
    return kept(i - 1, j, k) + kept(i + 1, j, k) + kept(i, j - 1, k) + kept(i, j + 1, k) +
           kept(i, j, k - 1) + kept(i, j, k + 1);
  };
  std::deque<std::array<int64_t, 3>> work;
  for (int64_t k = 0; k <= lat.n[2]; ++k)
    for (int64_t j = 0; j <= lat.n[1]; ++j)
      for (int64_t i = 0; i <= lat.n[0]; ++i)
        if (!kOk[mask_at(i, j, k)]) work.push_back({i, j, k});
  std::size_t removed = 0;
  while (!work.empty()) {
    auto [i, j, k] = work.front();
    work.pop_front();
    int m = mask_at(i, j, k);
    if (kOk[m]) continue;
    // Remove the loosest kept cell of the block (fewest kept face neighbours).
    int best = -1, best_n = 7;
    for (int b = 0; b < 8; ++b) {
      if (!(m >> b & 1)) continue;
      int n = face_neighbors(i - 1 + (b & 1), j - 1 + (b >> 1 & 1), k - 1 + (b >> 2 & 1));
      if (n < best_n) best = b, best_n = n;
    }
    int64_t ci = i - 1 + (best & 1), cj = j - 1 + (best >> 1 & 1), ck = k - 1 + (best >> 2 & 1);
    (*keep)[lat.Cell(ci, cj, ck)] = 0;
    ++removed;
    for (int c = 0; c < 8; ++c)
      work.push_back({ci + kHexCorner[c][0], cj + kHexCorner[c][1], ck + kHexCorner[c][2]});
  }
  return removed;
}

/** near[c] = 1 when cell c (closed box) overlaps a triangle: candidates from the triangles'
 *  bounding boxes, confirmed by the exact box-triangle test. */
std::vector<uint8_t> NearSurfaceCells(const Lattice& lat, const Surface& s,
                                      const geometry::Bvh& bvh) {
  std::vector<uint8_t> near(static_cast<std::size_t>(lat.CellCount()), 0);
  for (std::size_t t = 0; t < s.TriangleCount(); ++t) {
    std::array<int64_t, 3> lo, hi;
    for (int a = 0; a < 3; ++a) {
      double mn = 1e300, mx = -1e300;
      for (int c = 0; c < 3; ++c) {
        double x = s.positions[3 * s.triangles[3 * t + c] + a];
        mn = std::min(mn, x), mx = std::max(mx, x);
      }
      // Closed boxes: a triangle on a cell face touches the cells on both sides.
      double eps = 1e-9 * lat.h;
      lo[a] = std::clamp<int64_t>(static_cast<int64_t>(std::floor((mn - eps - lat.origin[a]) / lat.h)), 0, lat.n[a] - 1);
      hi[a] = std::clamp<int64_t>(static_cast<int64_t>(std::floor((mx + eps - lat.origin[a]) / lat.h)), 0, lat.n[a] - 1);
    }
    for (int64_t k = lo[2]; k <= hi[2]; ++k)
      for (int64_t j = lo[1]; j <= hi[1]; ++j)
        for (int64_t i = lo[0]; i <= hi[0]; ++i) near[lat.Cell(i, j, k)] = 1;
  }
  for (int64_t k = 0; k < lat.n[2]; ++k)
    for (int64_t j = 0; j < lat.n[1]; ++j)
      for (int64_t i = 0; i < lat.n[0]; ++i) {
        uint8_t& c = near[lat.Cell(i, j, k)];
        if (!c) continue;
        Box3 b;
        geometry::Vec3 p = lat.NodePoint(i, j, k);
        for (int a = 0; a < 3; ++a) b.min[a] = p[a], b.max[a] = p[a] + lat.h;
        c = bvh.BoxOverlapsAny(b) ? 1 : 0;
      }
  return near;
}

/** Marks the nodes of near cells (2 = "evaluate this node itself"). */
std::vector<uint8_t> NearNodes(const Lattice& lat, const std::vector<uint8_t>& near_cell) {
  std::vector<uint8_t> near(static_cast<std::size_t>(lat.NodeCount()), 0);
  for (int64_t k = 0; k < lat.n[2]; ++k)
    for (int64_t j = 0; j < lat.n[1]; ++j)
      for (int64_t i = 0; i < lat.n[0]; ++i)
        if (near_cell[lat.Cell(i, j, k)])
          for (int64_t v : CellNodes(lat, i, j, k)) near[v] = 1;
  return near;
}

/** Gives every node of the far region containing `seed` the status `in` (edges between
 *  far nodes cross no surface: every cell around them is surface-free). */
void FloodFar(const Lattice& lat, int64_t seed, uint8_t in, const std::vector<uint8_t>& near,
              std::vector<uint8_t>* status) {
  std::vector<int64_t> stack = {seed};
  (*status)[seed] = in;
  const int64_t sx = 1, sy = lat.n[0] + 1, sz = (lat.n[0] + 1) * (lat.n[1] + 1);
  while (!stack.empty()) {
    int64_t v = stack.back();
    stack.pop_back();
    int64_t i = v % sy, j = (v / sy) % (lat.n[1] + 1), k = v / sz;
    const int64_t steps[6] = {-sx, sx, -sy, sy, -sz, sz};
    const bool ok[6] = {i > 0, i < lat.n[0], j > 0, j < lat.n[1], k > 0, k < lat.n[2]};
    for (int d = 0; d < 6; ++d) {
      int64_t w = v + steps[d];
      if (!ok[d] || near[w] || (*status)[w] != 255) continue;
      (*status)[w] = in;
      stack.push_back(w);
    }
  }
}

/** Strictly inside: winding number >= 0.5 and farther than `tol` from the surface. A
 *  point on the surface (a model face lying on a grid plane) counts as outside, so the
 *  answer does not hang on the last bit of a winding number of 0.5, which can differ
 *  between math libraries (native glibc vs WebAssembly musl atan2). */
bool StrictlyInside(const geometry::Bvh& bvh, const geometry::Vec3& p, double tol) {
  if (!bvh.Inside(p)) return false;
  return bvh.Closest(p, tol * tol).triangle < 0;
}

/** Inside flag per lattice node: near nodes by their own winding number, far regions by
 *  one evaluation each. False when cancelled. */
bool ClassifyNodes(const Lattice& lat, const std::vector<uint8_t>& near_cell,
                   const geometry::Bvh& bvh, const FractionFn& progress,
                   std::vector<uint8_t>* inside) {
  std::vector<uint8_t> near = NearNodes(lat, near_cell);
  inside->assign(static_cast<std::size_t>(lat.NodeCount()), 255);
  for (int64_t k = 0; k <= lat.n[2]; ++k) {
    if (progress && !progress(0.8 * k / double(lat.n[2] + 1))) return false;
    for (int64_t j = 0; j <= lat.n[1]; ++j)
      for (int64_t i = 0; i <= lat.n[0]; ++i) {
        int64_t v = lat.Node(i, j, k);
        if ((*inside)[v] != 255) continue;
        geometry::Vec3 x = lat.NodePoint(i, j, k);
        uint8_t in = (near[v] ? StrictlyInside(bvh, x, kOnSurface * lat.h) : bvh.Inside(x)) ? 1 : 0;
        if (near[v]) {
          (*inside)[v] = in;
        } else {
          FloodFar(lat, v, in, near, inside);
        }
      }
  }
  return true;
}

}  // namespace

GridMeshResult GridToHexMesh(const grid::Grid& grid) {
  GridMeshResult r;
  Lattice lat;
  if (!UniformLattice(grid, &lat, &r.message)) {
    r.status = Status::kNotImplemented;
    return r;
  }
  std::vector<uint8_t> all(static_cast<std::size_t>(lat.CellCount()), 1);
  r.mesh = CellsToMesh(lat, all, HexOrigin::kGrid);
  return r;
}

CoreResult ExtractCore(const grid::Grid& grid, const Surface& surface, const geometry::Bvh& bvh,
                       const FractionFn& progress) {
  CoreResult r;
  Lattice lat;
  if (!UniformLattice(grid, &lat, &r.message)) {
    r.status = Status::kNotImplemented;
    return r;
  }
  std::vector<uint8_t> near_cell = NearSurfaceCells(lat, surface, bvh);
  std::vector<uint8_t> node_in;
  if (!ClassifyNodes(lat, near_cell, bvh, progress, &node_in)) {
    r.status = Status::kCancelled;
    r.message = "cancelled while classifying grid nodes";
    return r;
  }
  std::vector<uint8_t> keep(static_cast<std::size_t>(lat.CellCount()), 0);
  for (int64_t k = 0; k < lat.n[2]; ++k)
    for (int64_t j = 0; j < lat.n[1]; ++j)
      for (int64_t i = 0; i < lat.n[0]; ++i) {
        bool all_in = true;
        for (int64_t v : CellNodes(lat, i, j, k)) all_in &= node_in[v] != 0;
        if (!all_in) continue;
        geometry::Vec3 c = lat.NodePoint(i, j, k);
        for (double& x : c) x += 0.5 * lat.h;
        if (!near_cell[lat.Cell(i, j, k)] || StrictlyInside(bvh, c, kOnSurface * lat.h))
          keep[lat.Cell(i, j, k)] = 1;
      }
  if (progress && !progress(0.9)) {
    r.status = Status::kCancelled;
    r.message = "cancelled while selecting core cells";
    return r;
  }
  r.inside_cells = static_cast<std::size_t>(std::count(keep.begin(), keep.end(), 1));
  r.removed_for_manifold = MakeManifold(lat, &keep);
  if (r.removed_for_manifold > 0) {
    r.warnings.push_back({"core_manifold_cleanup",
                          std::to_string(r.removed_for_manifold) + " of " +
                              std::to_string(r.inside_cells) +
                              " inside cells removed so the core boundary is a 2-manifold"});
  }
  r.mesh = CellsToMesh(lat, keep, HexOrigin::kCore);
  if (r.mesh.HexCount() == 0) {
    r.status = Status::kEmptyInput;
    r.message = "no grid cell lies inside the solid: the grid is too coarse for this model "
                "(lower --size or raise --max-level)";
  }
  return r;
}

std::vector<uint32_t> BoundaryQuads(const HexMesh& mesh) {
  // Sorted face keys instead of a hash map: 20 bytes per face and no node allocations,
  // which matters for multi-million-cell grids in a 4 GB WebAssembly heap.
  struct Face {
    std::array<uint32_t, 4> key;
    uint32_t id;  // 6 * hex + face
    bool operator<(const Face& o) const { return key != o.key ? key < o.key : id < o.id; }
  };
  std::size_t nh = mesh.HexCount();
  std::vector<Face> faces(6 * nh);
  for (std::size_t h = 0; h < nh; ++h)
    for (int f = 0; f < 6; ++f) {
      Face& x = faces[6 * h + f];
      for (int c = 0; c < 4; ++c) x.key[c] = mesh.hexes[8 * h + kHexFaces[f][c]];
      std::sort(x.key.begin(), x.key.end());
      x.id = static_cast<uint32_t>(6 * h + f);
    }
  std::sort(faces.begin(), faces.end());
  std::vector<uint8_t> boundary(6 * nh, 0);
  for (std::size_t a = 0; a < faces.size();) {
    std::size_t b = a + 1;
    while (b < faces.size() && faces[b].key == faces[a].key) ++b;
    if (b - a == 1) boundary[faces[a].id] = 1;
    a = b;
  }
  std::vector<uint32_t> quads;
  for (std::size_t id = 0; id < boundary.size(); ++id) {
    if (!boundary[id]) continue;
    std::size_t h = id / 6, f = id % 6;
    for (int c = 0; c < 4; ++c) quads.push_back(mesh.hexes[8 * h + kHexFaces[f][c]]);
  }
  return quads;
}

}  // namespace hex::mesh
