// Triangle soup -> clean indexed surface: weld, drop degenerate and duplicate
// facets, edge adjacency, shells, consistent outward orientation.
//
// Choices (documented here once; the header states the contract):
//  - Exact weld hashes the float bit patterns of each corner (-0.0 counts as
//  0.0); vertex
//    ids follow the first appearance in the file, so results never depend on
//    hash order.
//  - Tolerance weld: vertices within weld_tolerance * bbox diagonal are merged
//  (union-find
//    over a uniform grid of cells 8 * tolerance wide, transitively); every
//    cluster takes the position of its lowest-numbered (first-seen) vertex.
//  - Degenerate: a repeated vertex index after welding, or a triangle whose
//  height over its
//    longest edge is at most 2^-22 * (largest absolute coordinate), i.e. within
//    about four float32 rounding steps of a line. Real facets in the corpus are
//    > 1e-5 relative, collinear slivers with a vertex on an edge are < 1e-7.
//  - Duplicates: same set of three vertices (either orientation); the first one
//  is kept.
//  - Shells are connected across every shared edge (manifold or not).
//  Orientation is made
//    consistent by breadth-first search across manifold edges only, so a shell
//    that is split by non-manifold edges may hold several independently
//    oriented "patches". Each patch is turned outward by the sign of its volume
//    about its shell's area centroid. Closed patches lying entirely inside
//    another closed patch (tested with the generalised winding number at sample
//    points) alternate: odd nesting depth = cavity, oriented inward (negative
//    volume). Closed patches that are partly inside another are reported as
//    self_intersection_suspected; intersections are not searched for otherwise.
#include "core/geometry/surface_repair.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <new>
#include <numeric>
#include <string>

namespace hex::geometry {
namespace {

using Vec3 = std::array<double, 3>;
constexpr double kPi = 3.14159265358979323846;

/** Union-find with path halving; the root of a set is always its smallest
 * member. */
class DisjointSets {
 public:
  explicit DisjointSets(std::size_t n) : parent_(n) {
    std::iota(parent_.begin(), parent_.end(), 0u);
  }
  uint32_t Find(uint32_t x) {
    while (parent_[x] != x) {
      parent_[x] = parent_[parent_[x]];
      x = parent_[x];
    }
    return x;
  }
  void Union(uint32_t a, uint32_t b) {
    a = Find(a);
    b = Find(b);
    if (a == b) return;
    if (a < b) std::swap(a, b);
    parent_[a] = b;
  }

 private:
  std::vector<uint32_t> parent_;
};

Vec3 Sub(const Vec3& a, const Vec3& b) {
  return {a[0] - b[0], a[1] - b[1], a[2] - b[2]};
}
double Dot(const Vec3& a, const Vec3& b) {
  return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}
Vec3 Cross(const Vec3& a, const Vec3& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
          a[0] * b[1] - a[1] * b[0]};
}

/** Everything the stages below share; positions are indexed by welded vertex
 * id. */
struct Work {
  std::vector<double> pos;       ///< 3 * #V
  std::vector<uint32_t> tris;    ///< 3 * #T
  std::vector<uint32_t> source;  ///< #T input triangle index
  std::vector<int32_t>
      mate;  ///< 3 * #T: the other half-edge of a manifold edge, or -1
  std::vector<int32_t> nbr;   ///< 3 * #T Surface::neighbors before orientation
  std::vector<uint8_t> flip;  ///< #T orientation reversed relative to the input
  std::vector<uint32_t> shell;  ///< #T
  std::vector<uint32_t> patch;  ///< #T orientation patch (manifold-connected)
  std::size_t patch_count = 0;
  std::size_t shell_count = 0;
  std::size_t orientation_conflicts = 0;
};

Vec3 Pos(const Work& w, uint32_t v) {
  return {w.pos[3 * v], w.pos[3 * v + 1], w.pos[3 * v + 2]};
}

std::string FirstFew(const std::vector<uint32_t>& items, std::size_t total) {
  std::string s;
  for (std::size_t i = 0; i < items.size(); ++i)
    s += (i ? ", " : "") + std::to_string(items[i]);
  if (total > items.size()) s += ", ...";
  return s;
}

std::string Fmt(double x) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", x);
  return buf;
}

std::string PointText(const Vec3& p) {
  std::string s(1, '(');
  s.append(Fmt(p[0])).append(" ").append(Fmt(p[1])).append(" ");
  return s.append(Fmt(p[2])).append(")");
}

// ---------------------------------------------------------------------------------------
// Welding

/** Component-wise comparisons (std::array's operators call memcmp here). */
template <typename T>
bool Equal3(const std::array<T, 3>& a, const std::array<T, 3>& b) {
  return a[0] == b[0] && a[1] == b[1] && a[2] == b[2];
}
template <typename T>
bool Less3(const std::array<T, 3>& a, const std::array<T, 3>& b) {
  if (a[0] != b[0]) return a[0] < b[0];
  if (a[1] != b[1]) return a[1] < b[1];
  return a[2] < b[2];
}

/** Float bits of a coordinate with -0.0 mapped to +0.0. */
uint32_t KeyBits(float f) {
  uint32_t b;
  std::memcpy(&b, &f, 4);
  return b == 0x80000000u ? 0u : b;
}

uint64_t HashKey(const uint32_t* k) {
  uint64_t h = (uint64_t{k[0]} * 0x9E3779B97F4A7C15ull) ^
               (uint64_t{k[1]} * 0xC2B2AE3D27D4EB4Full);
  h ^= uint64_t{k[2]} * 0x165667B19E3779F9ull;
  h ^= h >> 29;
  h *= 0xBF58476D1CE4E5B9ull;
  return h ^ (h >> 32);
}

/** Open-addressing table from corner bit patterns to vertex ids. Lookups only,
 *  never iterated, so the hash cannot influence the output. */
class VertexTable {
 public:
  explicit VertexTable(std::size_t expected) {
    std::size_t cap = 1024;
    while (cap < 2 * expected) cap *= 2;
    slots_.assign(cap, UINT32_MAX);
  }
  /// Vertex id of key k, inserting it as the next id when new.
  uint32_t Insert(const std::array<uint32_t, 3>& k, bool* inserted) {
    if (2 * (keys_.size() + 1) > slots_.size()) Grow();
    std::size_t slot = Find(k);
    *inserted = slots_[slot] == UINT32_MAX;
    if (*inserted) {
      slots_[slot] = static_cast<uint32_t>(keys_.size());
      keys_.push_back(k);
    }
    return slots_[slot];
  }

 private:
  std::size_t Find(const std::array<uint32_t, 3>& k) const {
    const std::size_t mask = slots_.size() - 1;
    std::size_t slot = HashKey(k.data()) & mask;
    while (slots_[slot] != UINT32_MAX && !Equal3(keys_[slots_[slot]], k)) {
      slot = (slot + 1) & mask;
    }
    return slot;
  }
  void Grow() {
    slots_.assign(2 * slots_.size(), UINT32_MAX);
    for (uint32_t id = 0; id < keys_.size(); ++id) slots_[Find(keys_[id])] = id;
  }

  std::vector<uint32_t> slots_;
  std::vector<std::array<uint32_t, 3>> keys_;
};

/** Exact weld: corner c -> vertex id (ids in first-appearance order); fills
 *  w.pos. */
std::vector<uint32_t> WeldExact(const std::vector<float>& corners, Work& w) {
  const std::size_t nc = corners.size() / 3;
  // Closed meshes have about one vertex per 6 corners; the table grows if not.
  VertexTable table(nc / 4);
  std::vector<uint32_t> corner_vertex(nc);
  w.pos.reserve(nc / 2);
  for (std::size_t c = 0; c < nc; ++c) {
    const float* p = &corners[3 * c];
    bool inserted = false;
    corner_vertex[c] =
        table.Insert({KeyBits(p[0]), KeyBits(p[1]), KeyBits(p[2])}, &inserted);
    if (inserted) {
      for (int d = 0; d < 3; ++d) w.pos.push_back(p[d] == 0.0f ? 0.0 : p[d]);
    }
  }
  return corner_vertex;
}

/** A vertex and its tolerance-weld grid cell; sorted by (cell, vertex). */
struct CellEntry {
  std::array<int64_t, 3> cell;
  uint32_t v;
  bool operator<(const CellEntry& o) const {
    return !Equal3(cell, o.cell) ? Less3(cell, o.cell) : v < o.v;
  }
};

/** Uniform grid for the tolerance weld: cells of 16 * tol, so most vertices
 *  are far from a cell face and need no neighbour-cell lookup. */
struct CellGrid {
  double cell = 0;
  Vec3 origin{};
  std::vector<CellEntry> entries;  ///< #V, sorted
};

CellGrid BuildCells(const Work& w, double tol, const Box3& box) {
  CellGrid g;
  const double extent =
      std::max({box.max[0] - box.min[0], box.max[1] - box.min[1],
                box.max[2] - box.min[2]});
  // The lower bound keeps cell indices far from int64 overflow.
  g.cell = std::max(16 * tol, extent * 0x1p-40);
  g.origin = {box.min[0], box.min[1], box.min[2]};
  const std::size_t nv = w.pos.size() / 3;
  g.entries.resize(nv);
  for (uint32_t v = 0; v < nv; ++v) {
    g.entries[v].v = v;
    for (int d = 0; d < 3; ++d) {
      g.entries[v].cell[d] = static_cast<int64_t>(
          std::floor((w.pos[3 * v + d] - g.origin[d]) / g.cell));
    }
  }
  std::sort(g.entries.begin(), g.entries.end());
  return g;
}

/** Unions v with every vertex within tol among entries [first, end of cell). */
void MatchRun(const Work& w, const CellGrid& g, std::size_t first, uint32_t v,
              double tol, DisjointSets& sets) {
  const std::array<int64_t, 3> c = g.entries[first].cell;
  const Vec3 p = Pos(w, v);
  for (std::size_t i = first;
       i < g.entries.size() && Equal3(g.entries[i].cell, c); ++i) {
    const Vec3 d = Sub(Pos(w, g.entries[i].v), p);
    if (Dot(d, d) <= tol * tol) sets.Union(v, g.entries[i].v);
  }
}

/** Looks up neighbour cell c (only cells after the vertex's own, so each pair
 *  of cells is compared once) and matches v against it. */
void MatchNeighbor(const Work& w, const CellGrid& g,
                   const std::array<int64_t, 3>& c, uint32_t v, double tol,
                   DisjointSets& sets) {
  const auto it =
      std::lower_bound(g.entries.begin(), g.entries.end(), CellEntry{c, 0});
  if (it != g.entries.end() && Equal3(it->cell, c)) {
    MatchRun(w, g, static_cast<std::size_t>(it - g.entries.begin()), v, tol,
             sets);
  }
}

/** Tolerance weld; returns vertex -> representative (smallest id in its
 *  cluster). */
std::vector<uint32_t> WeldTolerance(const Work& w, double tol,
                                    const Box3& box) {
  const std::size_t nv = w.pos.size() / 3;
  DisjointSets sets(nv);
  const CellGrid g = BuildCells(w, tol, box);
  const double margin = 1.5 * tol;
  for (std::size_t i = 0; i < nv; ++i) {
    const CellEntry& e = g.entries[i];
    if (i + 1 < nv && Equal3(g.entries[i + 1].cell, e.cell)) {
      MatchRun(w, g, i + 1, e.v, tol, sets);
    }
    int lo[3], hi[3];
    for (int d = 0; d < 3; ++d) {
      const double f = w.pos[3 * e.v + d] - g.origin[d] - e.cell[d] * g.cell;
      lo[d] = f <= margin ? -1 : 0;
      hi[d] = g.cell - f <= margin ? 1 : 0;
    }
    for (int dx = lo[0]; dx <= hi[0]; ++dx)
      for (int dy = lo[1]; dy <= hi[1]; ++dy)
        for (int dz = lo[2]; dz <= hi[2]; ++dz) {
          const std::array<int64_t, 3> c = {e.cell[0] + dx, e.cell[1] + dy,
                                            e.cell[2] + dz};
          if (Less3(e.cell, c)) MatchNeighbor(w, g, c, e.v, tol, sets);
        }
  }
  std::vector<uint32_t> rep(nv);
  for (uint32_t v = 0; v < nv; ++v) rep[v] = sets.Find(v);
  return rep;
}

// ---------------------------------------------------------------------------------------
// Triangle filtering

/** True when the triangle is a repeated-vertex or numerically collinear facet.
 */
bool IsDegenerate(const Work& w, const uint32_t* t, double height_tol) {
  if (t[0] == t[1] || t[1] == t[2] || t[0] == t[2]) return true;
  const Vec3 a = Pos(w, t[0]), b = Pos(w, t[1]), c = Pos(w, t[2]);
  const Vec3 n = Cross(Sub(b, a), Sub(c, a));
  const double l2 =
      std::max({Dot(Sub(b, a), Sub(b, a)), Dot(Sub(c, b), Sub(c, b)),
                Dot(Sub(a, c), Sub(a, c))});
  // |n| = 2 * area = height * longest edge.
  return Dot(n, n) <= height_tol * height_tol * l2;
}

/** Removes duplicate vertex sets, keeping the first; returns the number
 * dropped. */
std::size_t DropDuplicates(Work& w, std::vector<uint32_t>* dropped_sources) {
  const std::size_t nt = w.source.size();
  std::vector<std::array<uint32_t, 3>> key(nt);
  for (std::size_t t = 0; t < nt; ++t) {
    key[t] = {w.tris[3 * t], w.tris[3 * t + 1], w.tris[3 * t + 2]};
    std::sort(key[t].begin(), key[t].end());
  }
  std::vector<uint32_t> order(nt);
  std::iota(order.begin(), order.end(), 0u);
  std::sort(order.begin(), order.end(), [&](uint32_t a, uint32_t b) {
    return !Equal3(key[a], key[b]) ? Less3(key[a], key[b]) : a < b;
  });
  std::vector<uint8_t> keep(nt, 1);
  std::size_t dropped = 0;
  for (std::size_t i = 1; i < nt; ++i) {
    if (Equal3(key[order[i]], key[order[i - 1]])) {
      keep[order[i]] = 0;
      ++dropped;
    }
  }
  std::size_t out = 0;
  for (std::size_t t = 0; t < nt; ++t) {
    if (!keep[t]) {
      if (dropped_sources->size() < 5) dropped_sources->push_back(w.source[t]);
      continue;
    }
    for (int k = 0; k < 3; ++k) w.tris[3 * out + k] = w.tris[3 * t + k];
    w.source[out++] = w.source[t];
  }
  w.tris.resize(3 * out);
  w.source.resize(out);
  return dropped;
}

/** Keeps only referenced vertices, renumbered in their previous (first-seen)
 * order. */
void CompactVertices(Work& w) {
  const std::size_t nv = w.pos.size() / 3;
  std::vector<uint32_t> remap(nv, UINT32_MAX);
  for (uint32_t v : w.tris) remap[v] = 0;
  std::vector<double> pos;
  uint32_t next = 0;
  for (std::size_t v = 0; v < nv; ++v) {
    if (remap[v] == UINT32_MAX) continue;
    remap[v] = next++;
    pos.insert(pos.end(), w.pos.begin() + 3 * v, w.pos.begin() + 3 * v + 3);
  }
  for (uint32_t& v : w.tris) v = remap[v];
  w.pos = std::move(pos);
}

// ---------------------------------------------------------------------------------------
// Adjacency

uint32_t HalfEdgeFrom(const Work& w, std::size_t h) { return w.tris[h]; }
uint32_t HalfEdgeTo(const Work& w, std::size_t h) {
  return w.tris[3 * (h / 3) + (h % 3 + 1) % 3];
}

/** Half-edges grouped by undirected edge: bucketed by the lower vertex, then
 * sorted. */
std::vector<uint32_t> SortHalfEdges(const Work& w) {
  const std::size_t nh = w.tris.size(), nv = w.pos.size() / 3;
  std::vector<uint32_t> lo(nh), hi(nh);
  for (std::size_t h = 0; h < nh; ++h) {
    const uint32_t a = HalfEdgeFrom(w, h), b = HalfEdgeTo(w, h);
    lo[h] = std::min(a, b);
    hi[h] = std::max(a, b);
  }
  std::vector<uint32_t> offset(nv + 1, 0);
  for (std::size_t h = 0; h < nh; ++h) ++offset[lo[h] + 1];
  for (std::size_t v = 0; v < nv; ++v) offset[v + 1] += offset[v];
  std::vector<uint32_t> fill(offset.begin(), offset.end() - 1), order(nh);
  for (std::size_t h = 0; h < nh; ++h) {
    order[fill[lo[h]]++] = static_cast<uint32_t>(h);
  }
  // Buckets are small (the vertex valence) and already in half-edge order:
  // a stable insertion sort by the other vertex keeps (hi, h) order.
  for (std::size_t v = 0; v < nv; ++v) {
    for (uint32_t i = offset[v] + 1; i < offset[v + 1]; ++i) {
      const uint32_t h = order[i];
      uint32_t j = i;
      for (; j > offset[v] && hi[order[j - 1]] > hi[h]; --j)
        order[j] = order[j - 1];
      order[j] = h;
    }
  }
  return order;
}

/** Edge defects found while building adjacency, with the first few examples. */
struct EdgeReport {
  std::size_t open = 0, nonmanifold = 0, boundary_loops = 0;
  std::vector<std::array<uint32_t, 2>> nonmanifold_examples;  ///< vertex pairs
};

/** Fills w.mate / w.nbr, unions shells and counts open and non-manifold edges.
 */
EdgeReport BuildAdjacency(Work& w, DisjointSets& shells,
                          DisjointSets& boundary) {
  const std::size_t nh = w.tris.size();
  const std::vector<uint32_t> order = SortHalfEdges(w);
  w.mate.assign(nh, -1);
  w.nbr.assign(nh, Surface::kOpenEdge);
  EdgeReport rep;
  auto same = [&](uint32_t a, uint32_t b) {
    return std::minmax(HalfEdgeFrom(w, a), HalfEdgeTo(w, a)) ==
           std::minmax(HalfEdgeFrom(w, b), HalfEdgeTo(w, b));
  };
  for (std::size_t i = 0; i < nh;) {
    std::size_t j = i + 1;
    while (j < nh && same(order[i], order[j])) ++j;
    const uint32_t h0 = order[i];
    if (j - i == 1) {
      ++rep.open;
      boundary.Union(HalfEdgeFrom(w, h0), HalfEdgeTo(w, h0));
    } else if (j - i == 2) {
      const uint32_t h1 = order[i + 1];
      w.mate[h0] = static_cast<int32_t>(h1);
      w.mate[h1] = static_cast<int32_t>(h0);
      w.nbr[h0] = static_cast<int32_t>(h1 / 3);
      w.nbr[h1] = static_cast<int32_t>(h0 / 3);
    } else {
      ++rep.nonmanifold;
      if (rep.nonmanifold_examples.size() < 5) {
        rep.nonmanifold_examples.push_back(
            {HalfEdgeFrom(w, h0), HalfEdgeTo(w, h0)});
      }
      for (std::size_t k = i; k < j; ++k)
        w.nbr[order[k]] = Surface::kNonManifoldEdge;
    }
    for (std::size_t k = i + 1; k < j; ++k) shells.Union(h0 / 3, order[k] / 3);
    i = j;
  }
  return rep;
}

/** Number of connected components of the open-edge graph (boundary loops). */
std::size_t CountBoundaryLoops(const Work& w, DisjointSets& boundary) {
  std::vector<uint32_t> roots;
  for (std::size_t h = 0; h < w.tris.size(); ++h) {
    if (w.nbr[h] == Surface::kOpenEdge)
      roots.push_back(boundary.Find(HalfEdgeFrom(w, h)));
  }
  std::sort(roots.begin(), roots.end());
  return static_cast<std::size_t>(std::unique(roots.begin(), roots.end()) -
                                  roots.begin());
}

/** Shell id per triangle, numbered by the lowest triangle in each shell. */
void LabelShells(Work& w, DisjointSets& shells) {
  const std::size_t nt = w.source.size();
  w.shell.assign(nt, 0);
  std::vector<uint32_t> id(nt, UINT32_MAX);
  w.shell_count = 0;
  for (uint32_t t = 0; t < nt; ++t) {
    const uint32_t r = shells.Find(t);
    if (id[r] == UINT32_MAX) id[r] = static_cast<uint32_t>(w.shell_count++);
    w.shell[t] = id[r];
  }
}

// ---------------------------------------------------------------------------------------
// Orientation

/** Breadth-first consistent orientation across manifold edges; labels patches.
 */
void OrientPatches(Work& w) {
  const std::size_t nt = w.source.size();
  w.flip.assign(nt, 0);
  w.patch.assign(nt, UINT32_MAX);
  std::vector<uint32_t> queue;
  queue.reserve(nt);
  for (uint32_t seed = 0; seed < nt; ++seed) {
    if (w.patch[seed] != UINT32_MAX) continue;
    const uint32_t p = static_cast<uint32_t>(w.patch_count++);
    w.patch[seed] = p;
    queue.assign(1, seed);
    for (std::size_t q = 0; q < queue.size(); ++q) {
      const uint32_t t = queue[q];
      for (uint32_t h = 3 * t; h < 3 * t + 3; ++h) {
        if (w.mate[h] < 0) continue;
        const uint32_t m = static_cast<uint32_t>(w.mate[h]), u = m / 3;
        // Consistent neighbours traverse the shared edge in opposite
        // directions.
        const bool same_dir = HalfEdgeFrom(w, h) == HalfEdgeFrom(w, m);
        const uint8_t want = w.flip[t] ^ (same_dir ? 1 : 0);
        if (w.patch[u] == UINT32_MAX) {
          w.patch[u] = p;
          w.flip[u] = want;
          queue.push_back(u);
        } else if (w.flip[u] != want) {
          ++w.orientation_conflicts;
        }
      }
    }
  }
  w.orientation_conflicts /=
      2;  // each conflicting edge is seen from both sides
}

/** Signed volume of triangle t (current orientation) as a tetrahedron with apex
 * c. */
double TetVolume(const Work& w, uint32_t t, const Vec3& c) {
  const uint32_t* v = &w.tris[3 * t];
  const Vec3 a = Sub(Pos(w, v[0]), c);
  Vec3 b = Sub(Pos(w, v[1]), c), d = Sub(Pos(w, v[2]), c);
  if (w.flip[t]) std::swap(b, d);
  return Dot(a, Cross(b, d)) / 6.0;
}

/** Area-weighted centroid of each shell. */
std::vector<Vec3> ShellCentroids(const Work& w) {
  std::vector<Vec3> sum(w.shell_count, Vec3{0, 0, 0});
  std::vector<double> area(w.shell_count, 0.0);
  for (uint32_t t = 0; t < w.source.size(); ++t) {
    const uint32_t* v = &w.tris[3 * t];
    const Vec3 a = Pos(w, v[0]), b = Pos(w, v[1]), c = Pos(w, v[2]);
    const Vec3 n = Cross(Sub(b, a), Sub(c, a));
    const double ar = std::sqrt(Dot(n, n));
    for (int d = 0; d < 3; ++d)
      sum[w.shell[t]][d] += ar * (a[d] + b[d] + c[d]) / 3.0;
    area[w.shell[t]] += ar;
  }
  for (std::size_t s = 0; s < w.shell_count; ++s) {
    for (int d = 0; d < 3; ++d)
      sum[s][d] = area[s] > 0 ? sum[s][d] / area[s] : 0.0;
  }
  return sum;
}

/** Per-patch summary used by the outward and nesting steps. */
struct PatchInfo {
  std::vector<uint32_t> tris;  ///< triangles of the patch, increasing
  double volume = 0;  ///< about the shell centroid, current orientation
  double abs_volume =
      0;               ///< sum of |tetrahedron volumes|: the scale of `volume`
  bool closed = true;  ///< every edge manifold-matched inside the patch
  Box3 box;
};

std::vector<PatchInfo> CollectPatches(const Work& w,
                                      const std::vector<Vec3>& centroid) {
  std::vector<PatchInfo> info(w.patch_count);
  for (uint32_t t = 0; t < w.source.size(); ++t) {
    PatchInfo& p = info[w.patch[t]];
    p.tris.push_back(t);
    const double v = TetVolume(w, t, centroid[w.shell[t]]);
    p.volume += v;
    p.abs_volume += std::fabs(v);
    for (int k = 0; k < 3; ++k) {
      if (w.mate[3 * t + k] < 0) p.closed = false;
      const Vec3 q = Pos(w, w.tris[3 * t + k]);
      for (int d = 0; d < 3; ++d) {
        p.box.min[d] = std::min(p.box.min[d], q[d]);
        p.box.max[d] = std::max(p.box.max[d], q[d]);
      }
    }
  }
  return info;
}

/** A volume that is rounding noise (a flat or folded double-sided sheet)
 * decides nothing: such patches keep the orientation of their first triangle in
 * the file. */
bool Ambiguous(const PatchInfo& p) {
  return std::fabs(p.volume) <= 1e-9 * p.abs_volume;
}

void FlipPatch(Work& w, PatchInfo& p) {
  for (uint32_t t : p.tris) w.flip[t] ^= 1;
  p.volume = -p.volume;
}

/** Generalised winding number of closed patch p at point q (about 1 inside, 0
 * outside). */
double WindingNumber(const Work& w, const PatchInfo& p, const Vec3& q) {
  double sum = 0;
  for (uint32_t t : p.tris) {
    const uint32_t* v = &w.tris[3 * t];
    const Vec3 a = Sub(Pos(w, v[0]), q);
    Vec3 b = Sub(Pos(w, v[1]), q), c = Sub(Pos(w, v[2]), q);
    if (w.flip[t]) std::swap(b, c);
    const double la = std::sqrt(Dot(a, a)), lb = std::sqrt(Dot(b, b)),
                 lc = std::sqrt(Dot(c, c));
    const double det = Dot(a, Cross(b, c));
    const double den =
        la * lb * lc + Dot(a, b) * lc + Dot(b, c) * la + Dot(c, a) * lb;
    sum += 2.0 * std::atan2(det, den);  // solid angle (Van Oosterom & Strackee)
  }
  return sum / (4.0 * kPi);
}

bool BoxesOverlap(const Box3& a, const Box3& b) {
  for (int d = 0; d < 3; ++d) {
    if (a.max[d] < b.min[d] || b.max[d] < a.min[d]) return false;
  }
  return true;
}

/** Up to 16 sample points on patch a: centroids of triangles picked by a
 *  fixed pseudo-random stride, so file order (often face by face) does not
 *  bunch them together. */
std::vector<Vec3> SamplePoints(const Work& w, const PatchInfo& a) {
  std::vector<Vec3> pts;
  const std::size_t n = a.tris.size(), m = std::min<std::size_t>(16, n);
  for (std::size_t i = 0; i < m; ++i) {
    const std::size_t pick = m == n ? i : (i * 2654435761u + n / 2) % n;
    const uint32_t* v = &w.tris[3 * a.tris[pick]];
    Vec3 c{0, 0, 0};
    for (int k = 0; k < 3; ++k) {
      for (int d = 0; d < 3; ++d) c[d] += w.pos[3 * v[k] + d] / 3.0;
    }
    pts.push_back(c);
  }
  return pts;
}

/** Result of comparing closed patches pairwise for nesting. */
struct NestingReport {
  std::size_t cavities = 0;
  std::vector<std::array<uint32_t, 2>>
      intersecting;  ///< patch pairs partly inside
  bool skipped = false;
};

/** Orients closed patches nested at odd depth inward (cavities). */
NestingReport OrientNested(Work& w, std::vector<PatchInfo>& info) {
  constexpr double kMaxWork =
      5e7;  // triangle evaluations; beyond this the check is skipped
  NestingReport rep;
  std::vector<uint32_t> depth(info.size(), 0);
  double work = 0;
  for (uint32_t a = 0; a < info.size() && !rep.skipped; ++a) {
    if (!info[a].closed) continue;
    const std::vector<Vec3> pts = SamplePoints(w, info[a]);
    for (uint32_t b = 0; b < info.size(); ++b) {
      if (b == a || !info[b].closed || !BoxesOverlap(info[a].box, info[b].box))
        continue;
      work += static_cast<double>(pts.size() * info[b].tris.size());
      if (work > kMaxWork) {
        rep.skipped = true;
        break;
      }
      std::size_t inside = 0;
      for (const Vec3& q : pts)
        inside += WindingNumber(w, info[b], q) > 0.5 ? 1 : 0;
      if (inside == pts.size()) ++depth[a];
      if (inside > 0 && inside < pts.size() && a < b)
        rep.intersecting.push_back({a, b});
    }
  }
  if (rep.skipped) return rep;
  for (uint32_t a = 0; a < info.size(); ++a) {
    if (depth[a] % 2 == 1) {
      FlipPatch(w, info[a]);
      ++rep.cavities;
    }
  }
  return rep;
}

// ---------------------------------------------------------------------------------------
// Assembly

struct OrientReport {
  std::size_t inverted_patches = 0;
  NestingReport nesting;
  double volume = 0;
};

/** Consistent + outward orientation of every patch; fills w.flip. */
OrientReport Orient(Work& w) {
  OrientPatches(w);
  std::vector<PatchInfo> info = CollectPatches(w, ShellCentroids(w));
  for (PatchInfo& p : info) {
    if (p.volume < 0 && !Ambiguous(p)) FlipPatch(w, p);
  }
  OrientReport rep;
  rep.nesting = OrientNested(w, info);
  for (const PatchInfo& p : info) {
    rep.volume += p.volume;
    bool all = true;
    for (uint32_t t : p.tris) all = all && w.flip[t];
    if (all && !Ambiguous(p)) ++rep.inverted_patches;
  }
  return rep;
}

/** Moves the oriented work arrays into the Surface (flip = swap corners 1 and
 * 2). */
void FillSurface(Work& w, Surface& s) {
  const std::size_t nt = w.source.size();
  for (std::size_t t = 0; t < nt; ++t) {
    if (!w.flip[t]) continue;
    std::swap(w.tris[3 * t + 1], w.tris[3 * t + 2]);
    // Edges of (v0 v2 v1): (v0 v2) was edge 2, (v2 v1) edge 1, (v1 v0) edge 0.
    std::swap(w.nbr[3 * t], w.nbr[3 * t + 2]);
  }
  s.positions = std::move(w.pos);
  s.triangles = std::move(w.tris);
  s.source = std::move(w.source);
  s.neighbors = std::move(w.nbr);
  s.shell = std::move(w.shell);
}

Box3 BoundingBox(const std::vector<double>& pos) {
  Box3 b;
  for (std::size_t i = 0; i < pos.size(); i += 3) {
    for (int d = 0; d < 3; ++d) {
      b.min[d] = std::min(b.min[d], pos[i + d]);
      b.max[d] = std::max(b.max[d], pos[i + d]);
    }
  }
  return b;
}

double Diagonal(const Box3& b) {
  const Vec3 d =
      Sub({b.max[0], b.max[1], b.max[2]}, {b.min[0], b.min[1], b.min[2]});
  return std::sqrt(Dot(d, d));
}

double MaxAbsCoordinate(const Box3& b) {
  double m = 0;
  for (int d = 0; d < 3; ++d)
    m = std::max({m, std::fabs(b.min[d]), std::fabs(b.max[d])});
  return m;
}

RepairResult Fail(Status status, std::string message) {
  RepairResult r;
  r.status = status;
  r.message = std::move(message);
  return r;
}

/** Examples (input triangle indices) of what WeldAndFilter dropped. */
struct FilterReport {
  double tol = 0;
  std::vector<uint32_t> degenerate, duplicate;
};

/** Vertex -> representative after the optional tolerance pass. */
std::vector<uint32_t> Representatives(const Work& w, double tol,
                                      const Box3& box) {
  if (tol > 0) return WeldTolerance(w, tol, box);
  std::vector<uint32_t> rep(w.pos.size() / 3);
  std::iota(rep.begin(), rep.end(), 0u);
  return rep;
}

/** Soup -> welded, filtered triangles in w (steps 1-4); fills the matching
 *  stats. */
FilterReport WeldAndFilter(const TriangleSoup& soup,
                           const RepairOptions& options, Work& w,
                           SurfaceStats& stats) {
  FilterReport rep;
  const std::size_t nt = soup.Count();
  const std::vector<uint32_t> corner_vertex = WeldExact(soup.corners, w);
  stats.welded_exact = 3 * nt - w.pos.size() / 3;
  const Box3 box = BoundingBox(w.pos);
  rep.tol = options.weld_tolerance * Diagonal(box);
  const std::vector<uint32_t> root = Representatives(w, rep.tol, box);
  for (std::size_t v = 0; v < root.size(); ++v) {
    stats.welded_tolerance += root[v] != v;
  }
  const double height_tol = 0x1p-22 * MaxAbsCoordinate(box);
  w.tris.reserve(3 * nt);
  w.source.reserve(nt);
  for (uint32_t t = 0; t < nt; ++t) {
    const uint32_t tri[3] = {root[corner_vertex[3 * t]],
                             root[corner_vertex[3 * t + 1]],
                             root[corner_vertex[3 * t + 2]]};
    if (IsDegenerate(w, tri, height_tol)) {
      if (rep.degenerate.size() < 5) rep.degenerate.push_back(t);
      ++stats.degenerate_removed;
      continue;
    }
    w.tris.insert(w.tris.end(), tri, tri + 3);
    w.source.push_back(t);
  }
  stats.duplicates_removed = DropDuplicates(w, &rep.duplicate);
  CompactVertices(w);
  return rep;
}

/** Warnings for the weld and filter steps. */
void AddFilterWarnings(const FilterReport& f, const RepairOptions& options,
                       RepairResult& r) {
  const SurfaceStats& st = r.stats;
  if (st.welded_tolerance > 0) {
    r.warnings.push_back({"welded_tolerance",
                          std::to_string(st.welded_tolerance) +
                              " vertices merged with a neighbour closer than " +
                              Fmt(f.tol) + " (weld_tolerance " +
                              Fmt(options.weld_tolerance) +
                              " x bbox diagonal)"});
  }
  if (st.degenerate_removed > 0) {
    r.warnings.push_back(
        {"degenerate_removed",
         std::to_string(st.degenerate_removed) +
             " degenerate triangles removed (repeated vertex or zero area), "
             "input triangles " +
             FirstFew(f.degenerate, st.degenerate_removed)});
  }
  if (st.duplicates_removed > 0) {
    r.warnings.push_back(
        {"duplicates_removed",
         std::to_string(st.duplicates_removed) +
             " duplicate triangles removed (same three vertices as an earlier "
             "triangle), input triangles " +
             FirstFew(f.duplicate, st.duplicates_removed)});
  }
}

/** Warnings for open / non-manifold edges, shells and orientation. */
void AddTopologyWarnings(const Work& w, const EdgeReport& e,
                         const OrientReport& o, RepairResult& r) {
  if (e.open > 0) {
    r.warnings.push_back(
        {"open_edges", std::to_string(e.open) + " open (boundary) edges in " +
                           std::to_string(e.boundary_loops) +
                           " boundary loops: the surface is not closed"});
  }
  if (e.nonmanifold > 0) {
    std::string ex;
    for (const auto& pair : e.nonmanifold_examples) {
      ex += (ex.empty() ? "" : ", ") + PointText(Pos(w, pair[0])) + "-" +
            PointText(Pos(w, pair[1]));
    }
    r.warnings.push_back(
        {"nonmanifold_edges",
         std::to_string(e.nonmanifold) +
             " non-manifold edges (shared by 3 or more triangles), e.g. " + ex +
             (e.nonmanifold > e.nonmanifold_examples.size() ? ", ..." : "")});
  }
  if (o.nesting.cavities > 0) {
    r.warnings.push_back(
        {"cavities", std::to_string(o.nesting.cavities) +
                         " closed shells lie inside another shell and were "
                         "oriented as cavities (normals into the void)"});
  }
  if (!o.nesting.intersecting.empty()) {
    r.warnings.push_back(
        {"self_intersection_suspected",
         std::to_string(o.nesting.intersecting.size()) +
             " pairs of closed shells are partly inside each other (the "
             "surface intersects itself; treat the solid as their union)"});
  }
  if (o.nesting.skipped) {
    r.warnings.push_back(
        {"nesting_skipped",
         "too many overlapping shells: nested-shell (cavity) check skipped, "
         "every closed shell oriented outward"});
  }
}

void AddOrientationWarnings(const Work& w, const OrientReport& o,
                            RepairResult& r) {
  const std::size_t flipped = r.stats.flipped;
  if (flipped > 0) {
    std::vector<uint32_t> ex;
    for (uint32_t t = 0; t < w.flip.size() && ex.size() < 5; ++t) {
      if (w.flip[t]) ex.push_back(w.source[t]);
    }
    r.warnings.push_back(
        {"reoriented", std::to_string(flipped) +
                           " triangles flipped for consistent outward "
                           "orientation, input triangles " +
                           FirstFew(ex, flipped)});
  }
  if (o.inverted_patches > 0) {
    r.warnings.push_back(
        {"inverted_shells", std::to_string(o.inverted_patches) +
                                " shells were inside out (every facet "
                                "reversed) and were flipped whole"});
  }
  if (w.orientation_conflicts > 0) {
    r.warnings.push_back(
        {"non_orientable", std::to_string(w.orientation_conflicts) +
                               " edges could not be oriented consistently "
                               "(non-orientable surface)"});
  }
  if (w.shell_count > 1) {
    r.warnings.push_back(
        {"shells", std::to_string(w.shell_count) +
                       " separate shells (edge-connected components); shells "
                       "may overlap: only closed shells partly inside each "
                       "other are detected (by sampling), triangle-triangle "
                       "intersections are not searched for"});
  }
}

/** Input checks: a well-formed soup, finite coordinates, a sane option. */
RepairResult Validate(const TriangleSoup& soup, const RepairOptions& options) {
  const std::size_t nt = soup.Count();
  if (soup.corners.size() % 9 != 0) {
    return Fail(Status::kInternal, "triangle soup has " +
                                       std::to_string(soup.corners.size()) +
                                       " coordinates, not a multiple of 9");
  }
  if (nt == 0) return Fail(Status::kEmptyInput, "no triangles");
  if (nt > (UINT32_MAX - 3) / 3) {
    return Fail(Status::kTooLarge, "too many triangles for 32-bit indices");
  }
  for (std::size_t i = 0; i < soup.corners.size(); ++i) {
    if (!std::isfinite(soup.corners[i])) {
      return Fail(Status::kInvalidStl, "non-finite coordinate in triangle " +
                                           std::to_string(i / 9) +
                                           " (0-based)");
    }
  }
  if (!(options.weld_tolerance >= 0 && options.weld_tolerance < 1)) {
    return Fail(
        Status::kInvalidOption,
        "weld_tolerance must be in [0, 1), got " + Fmt(options.weld_tolerance));
  }
  return RepairResult{};
}

/** Steps 5-8 on filtered triangles: adjacency, shells, orientation, stats. */
void Topology(Work& w, RepairResult& r) {
  DisjointSets shells(w.source.size()), boundary(w.pos.size() / 3);
  EdgeReport edges = BuildAdjacency(w, shells, boundary);
  edges.boundary_loops = CountBoundaryLoops(w, boundary);
  LabelShells(w, shells);
  const OrientReport orient = Orient(w);
  r.stats.flipped =
      static_cast<std::size_t>(std::count(w.flip.begin(), w.flip.end(), 1));
  r.stats.open_edges = edges.open;
  r.stats.nonmanifold_edges = edges.nonmanifold;
  r.stats.shells = w.shell_count;
  r.stats.volume = orient.volume;
  r.stats.bbox = BoundingBox(w.pos);
  AddTopologyWarnings(w, edges, orient, r);
  AddOrientationWarnings(w, orient, r);
  FillSurface(w, r.surface);
  r.stats.triangles = r.surface.TriangleCount();
  r.stats.vertices = r.surface.VertexCount();
}

RepairResult Repair(const TriangleSoup& soup, const RepairOptions& options) {
  RepairResult r = Validate(soup, options);
  if (r.status != Status::kOk) return r;
  Work w;
  const FilterReport filtered = WeldAndFilter(soup, options, w, r.stats);
  r.stats.input_triangles = soup.Count();
  r.stats.ascii = soup.ascii;
  AddFilterWarnings(filtered, options, r);
  if (w.source.empty()) {
    r.status = Status::kEmptyInput;
    r.message =
        "no triangles left after removing " +
        std::to_string(r.stats.degenerate_removed) + " degenerate and " +
        std::to_string(r.stats.duplicates_removed) + " duplicate triangles";
    return r;
  }
  Topology(w, r);
  return r;
}

}  // namespace

RepairResult RepairSurface(const TriangleSoup& soup,
                           const RepairOptions& options) {
  try {
    return Repair(soup, options);
  } catch (const std::bad_alloc&) {
    return Fail(Status::kInternal, "out of memory while repairing " +
                                       std::to_string(soup.Count()) +
                                       " triangles");
  }
}

}  // namespace hex::geometry
