// The jagged core mesh on any conforming hex mesh of the grid (see core_mesh.h).
#include "core/mesh/core_mesh.h"

#include <algorithm>
#include <array>
#include <cmath>

#include "core/geometry/vec3.h"
#include "core/mesh/conforming.h"
#include "core/mesh/hex_topology.h"

namespace hex::mesh {
namespace {

using geometry::Vec3;

/** Distance to the surface, relative to the cell size, below which a point counts as on
 *  the surface. */
constexpr double kOnSurface = 1e-6;
/** A boundary node is seen from outside when one direction makes a cosine of at least this
 *  with the outward normal of every boundary quad at it. */
constexpr double kVisibleCos = 0.05;

Vec3 Node(const HexMesh& m, uint32_t v) {
  return {m.positions[3 * v], m.positions[3 * v + 1], m.positions[3 * v + 2]};
}

Box3 HexBox(const HexMesh& m, std::size_t h) {
  Box3 b;
  for (int c = 0; c < 8; ++c) {
    Vec3 p = Node(m, m.hexes[8 * h + c]);
    for (int a = 0; a < 3; ++a) b.min[a] = std::min(b.min[a], p[a]), b.max[a] = std::max(b.max[a], p[a]);
  }
  return b;
}

double BoxSize(const Box3& b) {
  return std::max({b.max[0] - b.min[0], b.max[1] - b.min[1], b.max[2] - b.min[2]});
}

/** Strictly inside: winding number >= 0.5 and farther than `tol` from the surface. A
 *  point on the surface (a model face lying on a grid plane) counts as outside, so the
 *  answer does not hang on the last bit of a winding number of 0.5, which can differ
 *  between math libraries (native glibc vs WebAssembly musl atan2). */
bool StrictlyInside(const geometry::Bvh& bvh, const Vec3& p, double tol) {
  if (!bvh.Inside(p)) return false;
  return bvh.Closest(p, tol * tol).triangle < 0;
}

/** Compressed node -> hex incidence. */
struct Incidence {
  std::vector<uint32_t> offset, hexes;
  Incidence(const HexMesh& m) : offset(m.NodeCount() + 1, 0) {
    for (uint32_t v : m.hexes) ++offset[v + 1];
    for (std::size_t i = 1; i < offset.size(); ++i) offset[i] += offset[i - 1];
    hexes.resize(m.hexes.size());
    std::vector<uint32_t> at(offset.begin(), offset.end() - 1);
    for (std::size_t i = 0; i < m.hexes.size(); ++i) hexes[at[m.hexes[i]]++] = static_cast<uint32_t>(i / 8);
  }
};

/** Inside flag per node: nodes of near cells by their own winding number, the nodes of
 *  each connected region of far cells (no surface in their closed boxes, so one status)
 *  by one evaluation. False when cancelled. */
bool ClassifyNodes(const HexMesh& m, const std::vector<uint8_t>& near, const std::vector<double>& size,
                   const geometry::Bvh& bvh, const FractionFn& progress, std::vector<uint8_t>* in) {
  const std::size_t nh = m.HexCount(), nn = m.NodeCount();
  std::vector<double> node_size(nn, 0);
  std::vector<uint8_t> near_node(nn, 0);
  for (std::size_t h = 0; h < nh; ++h)
    for (int c = 0; c < 8; ++c) {
      uint32_t v = m.hexes[8 * h + c];
      node_size[v] = std::max(node_size[v], size[h]);
      near_node[v] |= near[h];
    }
  in->assign(nn, 255);
  for (uint32_t v = 0; v < nn; ++v) {
    if (progress && (v & 0xffff) == 0 && !progress(0.1 + 0.4 * v / double(nn))) return false;
    if (near_node[v]) (*in)[v] = StrictlyInside(bvh, Node(m, v), kOnSurface * node_size[v]) ? 1 : 0;
  }
  Incidence inc(m);
  std::vector<uint8_t> seen(nh, 0);
  std::vector<uint32_t> stack;
  for (std::size_t h0 = 0; h0 < nh; ++h0) {
    if (near[h0] || seen[h0]) continue;
    uint32_t v0 = m.hexes[8 * h0];
    uint8_t status = (*in)[v0] != 255 ? (*in)[v0] : (bvh.Inside(Node(m, v0)) ? 1 : 0);
    seen[h0] = 1;
    stack.assign(1, static_cast<uint32_t>(h0));
    while (!stack.empty()) {
      uint32_t h = stack.back();
      stack.pop_back();
      for (int c = 0; c < 8; ++c) {
        uint32_t v = m.hexes[8 * h + c];
        if ((*in)[v] == 255) (*in)[v] = status;
        if (near_node[v]) continue;  // the region goes on only through far nodes
        for (uint32_t i = inc.offset[v]; i < inc.offset[v + 1]; ++i) {
          uint32_t g = inc.hexes[i];
          if (!near[g] && !seen[g]) seen[g] = 1, stack.push_back(g);
        }
      }
    }
  }
  return true;
}

/** Neighbour across each face (6 per hex), -1 on the mesh boundary. */
std::vector<int64_t> FaceNeighbors(const HexMesh& m) {
  // The sorted node ids packed two to a word: the same order as comparing the four ids
  // in turn, with two integer comparisons instead of std::array's memcmp and loop (the sort
  // was a fifth of a core stage's time on a 224k-cell grid).
  struct Face {
    uint64_t hi, lo;
    uint32_t id;
    bool operator<(const Face& o) const {
      return hi != o.hi ? hi < o.hi : (lo != o.lo ? lo < o.lo : id < o.id);
    }
    bool SameKey(const Face& o) const { return hi == o.hi && lo == o.lo; }
  };
  const std::size_t nh = m.HexCount();
  std::vector<Face> faces(6 * nh);
  for (std::size_t h = 0; h < nh; ++h)
    for (int f = 0; f < 6; ++f) {
      std::array<uint32_t, 4> key;
      for (int c = 0; c < 4; ++c) key[c] = m.hexes[8 * h + kHexFaces[f][c]];
      std::sort(key.begin(), key.end());
      Face& x = faces[6 * h + f];
      x.hi = uint64_t{key[0]} << 32 | key[1];
      x.lo = uint64_t{key[2]} << 32 | key[3];
      x.id = static_cast<uint32_t>(6 * h + f);
    }
  std::sort(faces.begin(), faces.end());
  std::vector<int64_t> nb(6 * nh, -1);
  for (std::size_t a = 0; a + 1 < faces.size(); ++a)
    if (faces[a].SameKey(faces[a + 1])) {
      nb[faces[a].id] = faces[a + 1].id / 6;
      nb[faces[a + 1].id] = faces[a].id / 6;
    }
  return nb;
}

/** Boundary quads of the kept cells: (hex, face) pairs. */
std::vector<uint32_t> KeptBoundary(const std::vector<int64_t>& nb, const std::vector<uint8_t>& keep) {
  std::vector<uint32_t> out;
  for (std::size_t id = 0; id < nb.size(); ++id)
    if (keep[id / 6] && (nb[id] < 0 || !keep[nb[id]])) out.push_back(static_cast<uint32_t>(id));
  return out;
}

/** Nodes where the kept cells' boundary is not a 2-manifold: an edge not in exactly two
 *  boundary quads, or a vertex whose boundary quads form more than one fan. */
std::vector<uint32_t> NonManifoldNodes(const HexMesh& m, const std::vector<uint32_t>& bfaces) {
  const std::size_t nq = bfaces.size();
  auto corner = [&](std::size_t q, int k) { return m.hexes[8 * (bfaces[q] / 6) + kHexFaces[bfaces[q] % 6][k]]; };
  struct Edge {
    uint32_t a, b, q;
    bool operator<(const Edge& o) const { return a != o.a ? a < o.a : (b != o.b ? b < o.b : q < o.q); }
  };
  std::vector<Edge> edges;
  edges.reserve(4 * nq);
  for (std::size_t q = 0; q < nq; ++q)
    for (int k = 0; k < 4; ++k) {
      uint32_t a = corner(q, k), b = corner(q, (k + 1) % 4);
      edges.push_back({std::min(a, b), std::max(a, b), static_cast<uint32_t>(q)});
    }
  std::sort(edges.begin(), edges.end());
  // Union-find over (quad, corner) incidences: two quads sharing a manifold edge join at
  // both of its ends; a vertex is manifold when its incidences form one set.
  std::vector<uint32_t> parent(4 * nq);
  for (std::size_t i = 0; i < parent.size(); ++i) parent[i] = static_cast<uint32_t>(i);
  auto find = [&](uint32_t x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  };
  auto slot = [&](uint32_t q, uint32_t v) {
    for (int k = 0; k < 4; ++k)
      if (corner(q, k) == v) return 4 * q + k;
    return 4 * q;
  };
  std::vector<uint32_t> bad;
  for (std::size_t i = 0; i < edges.size();) {
    std::size_t j = i;
    while (j < edges.size() && edges[j].a == edges[i].a && edges[j].b == edges[i].b) ++j;
    if (j - i != 2) {
      bad.push_back(edges[i].a);
      bad.push_back(edges[i].b);
    } else {
      for (uint32_t v : {edges[i].a, edges[i].b}) {
        uint32_t x = find(slot(edges[i].q, v)), y = find(slot(edges[i + 1].q, v));
        if (x != y) parent[std::max(x, y)] = std::min(x, y);
      }
    }
    i = j;
  }
  std::vector<std::pair<uint32_t, uint32_t>> roots;  // (vertex, root)
  roots.reserve(4 * nq);
  for (std::size_t q = 0; q < nq; ++q)
    for (int k = 0; k < 4; ++k) roots.push_back({corner(q, k), find(static_cast<uint32_t>(4 * q + k))});
  std::sort(roots.begin(), roots.end());
  roots.erase(std::unique(roots.begin(), roots.end()), roots.end());
  for (std::size_t i = 0; i + 1 < roots.size(); ++i)
    if (roots[i].first == roots[i + 1].first) bad.push_back(roots[i].first);
  std::sort(bad.begin(), bad.end());
  bad.erase(std::unique(bad.begin(), bad.end()), bad.end());
  return bad;
}

/** Boundary nodes that no single direction sees from outside: for each, the candidates
 *  (the area-weighted and the plain mean of the outward unit normals of its boundary quads,
 *  each normal, the mean of each pair) all make a cosine below `tau` with some quad's
 *  normal. A buffer layer cannot grow out of such a node without folding (HO-C's normal
 *  test, ../shared/reference/matching-and-quality.md section 1, with candidates instead of
 *  146 sphere samples). */
std::vector<uint32_t> InvisibleNodes(const HexMesh& m, const std::vector<uint32_t>& bfaces, double tau) {
  std::vector<std::pair<uint32_t, uint32_t>> at;  // (node, boundary face index)
  at.reserve(4 * bfaces.size());
  std::vector<Vec3> normal(bfaces.size()), area(bfaces.size());
  for (std::size_t q = 0; q < bfaces.size(); ++q) {
    const uint32_t h = bfaces[q] / 6, f = bfaces[q] % 6;
    Vec3 c[4];
    for (int k = 0; k < 4; ++k) {
      const uint32_t v = m.hexes[8 * h + kHexFaces[f][k]];
      c[k] = Node(m, v);
      at.push_back({v, static_cast<uint32_t>(q)});
    }
    area[q] = geometry::Cross(geometry::Sub(c[2], c[0]), geometry::Sub(c[3], c[1]));
    const double l = geometry::Length(area[q]);
    normal[q] = l > 0 ? Vec3{area[q][0] / l, area[q][1] / l, area[q][2] / l} : Vec3{0, 0, 0};
  }
  std::sort(at.begin(), at.end());
  std::vector<uint32_t> bad;
  std::vector<Vec3> cands;
  for (std::size_t i = 0; i < at.size();) {
    std::size_t j = i;
    while (j < at.size() && at[j].first == at[i].first) ++j;
    Vec3 w{0, 0, 0}, p{0, 0, 0};
    cands.clear();
    for (std::size_t k = i; k < j; ++k)
      for (int a = 0; a < 3; ++a) w[a] += area[at[k].second][a], p[a] += normal[at[k].second][a];
    cands.push_back(w);
    cands.push_back(p);
    for (std::size_t k = i; k < j; ++k) {
      const Vec3& nk = normal[at[k].second];
      cands.push_back(nk);
      for (std::size_t l = k + 1; l < j; ++l) {
        const Vec3& nl = normal[at[l].second];
        cands.push_back({nk[0] + nl[0], nk[1] + nl[1], nk[2] + nl[2]});
      }
    }
    bool seen = false;
    for (const Vec3& d : cands) {
      const double l = geometry::Length(d);
      if (!(l > 0)) continue;
      bool all = true;
      for (std::size_t k = i; k < j && all; ++k) all = geometry::Dot(d, normal[at[k].second]) >= tau * l;
      if (all) {
        seen = true;
        break;
      }
    }
    if (!seen) bad.push_back(at[i].first);
    i = j;
  }
  return bad;
}

/** Removes kept cells until the kept boundary is a closed 2-manifold (and, with `visible`,
 *  every boundary node is seen from outside: InvisibleNodes); returns how many. At each bad
 *  node the kept cell with the fewest kept face neighbours goes.
 *
 *  Incremental: both tests at a node depend only on the boundary quads at it, and removing
 *  a cell changes boundary quads only at its own 8 nodes (every bad node loses a cell, so
 *  it is among them). After the first pass over the whole boundary, each round re-tests
 *  just the nodes of the cells it removed, on the kept boundary quads of the kept cells at
 *  those nodes (in ascending face order, as KeptBoundary lists them, so the visibility
 *  test adds the same normals in the same order): the same rounds and the same cells as
 *  re-testing everything, for a fraction of the time (re-testing the whole boundary each
 *  round was half of mixed_orientation_rotor's 45 s core stage). */
std::size_t MakeManifold(const HexMesh& m, const std::vector<int64_t>& nb, std::vector<uint8_t>* keep,
                         bool visible = false) {
  Incidence inc(m);
  std::size_t removed = 0;
  const std::vector<uint32_t> all = KeptBoundary(nb, *keep);
  std::vector<uint32_t> manifold_bad = NonManifoldNodes(m, all);  // sorted, unique
  std::vector<uint32_t> invisible = visible ? InvisibleNodes(m, all, kVisibleCos) : std::vector<uint32_t>{};
  std::vector<uint8_t> retest(m.NodeCount(), 0);
  // Replaces the entries of `set` at nodes marked in `retest` by those of `fresh` there.
  auto update = [&](std::vector<uint32_t>* set, const std::vector<uint32_t>& fresh) {
    std::vector<uint32_t> out;
    for (uint32_t v : *set)
      if (!retest[v]) out.push_back(v);
    for (uint32_t v : fresh)
      if (retest[v]) out.push_back(v);
    std::sort(out.begin(), out.end());
    set->swap(out);
  };
  for (;;) {
    const std::vector<uint32_t>& bad = !manifold_bad.empty() ? manifold_bad : invisible;
    if (bad.empty()) return removed;
    std::vector<uint32_t> drop;
    for (uint32_t v : bad) {
      int64_t best = -1;
      int best_n = 7;
      for (uint32_t i = inc.offset[v]; i < inc.offset[v + 1]; ++i) {
        uint32_t h = inc.hexes[i];
        if (!(*keep)[h]) continue;
        int n = 0;
        for (int f = 0; f < 6; ++f) n += nb[6 * h + f] >= 0 && (*keep)[nb[6 * h + f]];
        if (n < best_n) best = h, best_n = n;
      }
      if (best >= 0) drop.push_back(static_cast<uint32_t>(best));
    }
    for (uint32_t h : drop) removed += (*keep)[h], (*keep)[h] = 0;
    std::vector<uint32_t> nodes, faces;
    for (uint32_t h : drop)
      for (int c = 0; c < 8; ++c) nodes.push_back(m.hexes[8 * h + c]);
    std::sort(nodes.begin(), nodes.end());
    nodes.erase(std::unique(nodes.begin(), nodes.end()), nodes.end());
    for (uint32_t v : nodes) {
      retest[v] = 1;
      for (uint32_t i = inc.offset[v]; i < inc.offset[v + 1]; ++i) {
        const uint32_t h = inc.hexes[i];
        if (!(*keep)[h]) continue;
        for (uint32_t f = 0; f < 6; ++f) {
          const int64_t o = nb[6 * h + f];
          if (o < 0 || !(*keep)[o]) faces.push_back(6 * h + f);
        }
      }
    }
    std::sort(faces.begin(), faces.end());
    faces.erase(std::unique(faces.begin(), faces.end()), faces.end());
    update(&manifold_bad, NonManifoldNodes(m, faces));
    if (visible) update(&invisible, InvisibleNodes(m, faces, kVisibleCos));
    for (uint32_t v : nodes) retest[v] = 0;
  }
}

/** The kept cells as a mesh, origin kCore, nodes renumbered in first-use order. */
HexMesh KeptMesh(const HexMesh& g, const std::vector<uint8_t>& keep) {
  HexMesh m;
  std::vector<int64_t> id(g.NodeCount(), -1);
  for (std::size_t h = 0; h < g.HexCount(); ++h) {
    if (!keep[h]) continue;
    for (int c = 0; c < 8; ++c) {
      uint32_t v = g.hexes[8 * h + c];
      if (id[v] < 0) {
        id[v] = static_cast<int64_t>(m.positions.size() / 3);
        for (int a = 0; a < 3; ++a) m.positions.push_back(g.positions[3 * v + a]);
      }
      m.hexes.push_back(static_cast<uint32_t>(id[v]));
    }
    m.level.push_back(h < g.level.size() ? g.level[h] : 0);
    if (!g.templ.empty()) m.templ.push_back(g.templ[h]);
    m.origin.push_back(static_cast<uint8_t>(HexOrigin::kCore));
  }
  return m;
}

/** Inside cells: 8 inside corners and, for cells near the surface, an inside centroid. */
std::vector<uint8_t> InsideCells(const HexMesh& g, const std::vector<uint8_t>& node_in,
                                 const std::vector<uint8_t>& near, const std::vector<double>& size,
                                 const geometry::Bvh& bvh) {
  std::vector<uint8_t> keep(g.HexCount(), 0);
  for (std::size_t h = 0; h < g.HexCount(); ++h) {
    bool all_in = true;
    for (int c = 0; c < 8; ++c) all_in &= node_in[g.hexes[8 * h + c]] == 1;
    if (!all_in) continue;
    if (!near[h]) {
      keep[h] = 1;
      continue;
    }
    Vec3 ctr{0, 0, 0};
    for (int c = 0; c < 8; ++c) {
      Vec3 p = Node(g, g.hexes[8 * h + c]);
      for (int a = 0; a < 3; ++a) ctr[a] += p[a] / 8;
    }
    keep[h] = StrictlyInside(bvh, ctr, kOnSurface * size[h]) ? 1 : 0;
  }
  return keep;
}

/** Removes kept cells with a node closer to the surface than margin x the cell size. */
std::size_t ApplyMargin(const HexMesh& g, const std::vector<double>& size, double margin,
                        const geometry::Bvh& bvh, std::vector<uint8_t>* keep) {
  if (margin <= 0) return 0;
  std::vector<double> reach(g.NodeCount(), 0);  // largest margin distance asked at a node
  for (std::size_t h = 0; h < g.HexCount(); ++h)
    if ((*keep)[h])
      for (int c = 0; c < 8; ++c) {
        double& r = reach[g.hexes[8 * h + c]];
        r = std::max(r, margin * size[h]);
      }
  std::vector<double> dist(g.NodeCount(), 1e300);
  for (uint32_t v = 0; v < g.NodeCount(); ++v) {
    if (reach[v] <= 0) continue;
    geometry::ClosestHit hit = bvh.Closest(Node(g, v), reach[v] * reach[v]);
    if (hit.triangle >= 0) dist[v] = std::sqrt(hit.distance2);
  }
  std::size_t removed = 0;
  for (std::size_t h = 0; h < g.HexCount(); ++h) {
    if (!(*keep)[h]) continue;
    for (int c = 0; c < 8; ++c)
      if (dist[g.hexes[8 * h + c]] < margin * size[h]) {
        (*keep)[h] = 0;
        ++removed;
        break;
      }
  }
  return removed;
}

}  // namespace

CoreCells ClassifyCells(const HexMesh& grid, const geometry::Bvh& bvh, const FractionFn& progress) {
  CoreCells r;
  const std::size_t nh = grid.HexCount();
  std::vector<uint8_t> near(nh, 0);
  r.size.assign(nh, 0);
  for (std::size_t h = 0; h < nh; ++h) {
    if (progress && (h & 0xffff) == 0 && !progress(0.1 * h / double(nh + 1))) {
      r.status = Status::kCancelled;
      r.message = "cancelled while finding the cells near the surface";
      return r;
    }
    Box3 b = HexBox(grid, h);
    r.size[h] = BoxSize(b);
    near[h] = bvh.BoxOverlapsAny(b) ? 1 : 0;
  }
  std::vector<uint8_t> node_in;
  if (!ClassifyNodes(grid, near, r.size, bvh, progress, &node_in)) {
    r.status = Status::kCancelled;
    r.message = "cancelled while classifying grid nodes";
    return r;
  }
  r.inside = InsideCells(grid, node_in, near, r.size, bvh);
  return r;
}

CoreResult ExtractCore(const HexMesh& grid, const Surface& surface, const geometry::Bvh& bvh,
                       const CoreOptions& options, const FractionFn& progress) {
  (void)surface;
  CoreCells cells = ClassifyCells(grid, bvh, progress);
  if (cells.status != Status::kOk) {
    CoreResult r;
    r.status = cells.status;
    r.message = cells.message;
    return r;
  }
  if (progress && !progress(0.7)) {
    CoreResult r;
    r.status = Status::kCancelled;
    r.message = "cancelled while selecting core cells";
    return r;
  }
  return ExtractCore(grid, cells, bvh, options);
}

CoreResult ExtractCore(const HexMesh& grid, const CoreCells& cells, const geometry::Bvh& bvh,
                       const CoreOptions& options) {
  CoreResult r;
  if (cells.inside.size() != grid.HexCount() || cells.size.size() != grid.HexCount()) {
    r.status = Status::kInvalidOption;
    r.message = "core: the cell classification is not of this grid";
    return r;
  }
  std::vector<uint8_t> keep = cells.inside;
  const std::vector<double>& size = cells.size;
  r.inside_cells = static_cast<std::size_t>(std::count(keep.begin(), keep.end(), 1));
  r.removed_for_margin = ApplyMargin(grid, size, options.margin, bvh, &keep);
  const std::vector<int64_t> nb = FaceNeighbors(grid);
  r.removed_for_manifold = MakeManifold(grid, nb, &keep);
  if (options.visible_normals) {
    r.removed_for_visibility = MakeManifold(grid, nb, &keep, true);
    if (r.removed_for_visibility > 0)
      r.warnings.push_back({"core_visibility_cleanup",
                            std::to_string(r.removed_for_visibility) + " of " +
                                std::to_string(r.inside_cells) +
                                " inside cells removed so that every core boundary node can grow "
                                "a buffer hex without folding"});
  }
  if (r.removed_for_manifold > 0)
    r.warnings.push_back({"core_manifold_cleanup",
                          std::to_string(r.removed_for_manifold) + " of " +
                              std::to_string(r.inside_cells) +
                              " inside cells removed so the core boundary is a 2-manifold"});
  r.mesh = KeptMesh(grid, keep);
  if (r.mesh.HexCount() == 0) {
    r.status = Status::kEmptyInput;
    r.message = r.removed_for_visibility > 0
                    ? "every inside grid cell was removed so that a buffer layer can grow out of "
                      "the core: the solid is at most one cell thick everywhere (lower --size or "
                      "raise --max-level)"
                : r.inside_cells > 0
                    ? "every inside grid cell lies closer to the surface than --core-margin "
                      "allows: the grid is too coarse for this model (lower --size or raise "
                      "--max-level)"
                    : "no grid cell lies inside the solid: the grid is too coarse for this "
                      "model (lower --size or raise --max-level)";
  }
  return r;
}

CoreResult ExtractCore(const grid::Grid& grid, const Surface& surface, const geometry::Bvh& bvh,
                       const CoreOptions& options, const FractionFn& progress) {
  ConformingResult c = BuildConformingGrid(grid);
  if (c.status != Status::kOk) {
    CoreResult r;
    r.status = c.status;
    r.message = c.message;
    return r;
  }
  return ExtractCore(c.mesh, surface, bvh, options, progress);
}

std::vector<uint32_t> BoundaryQuads(const HexMesh& mesh) {
  // Sorted face keys (FaceNeighbors) instead of a hash map: 20 bytes per face and no node
  // allocations, which matters for multi-million-cell grids in a 4 GB WebAssembly heap.
  std::vector<int64_t> nb = FaceNeighbors(mesh);
  std::vector<uint32_t> quads;
  for (std::size_t id = 0; id < nb.size(); ++id) {
    if (nb[id] >= 0) continue;
    std::size_t h = id / 6, f = id % 6;
    for (int c = 0; c < 4; ++c) quads.push_back(mesh.hexes[8 * h + kHexFaces[f][c]]);
  }
  return quads;
}

}  // namespace hex::mesh
