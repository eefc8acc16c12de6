// Sharp-feature capture on the core's boundary quad graph, in the order of Gao, Shen and
// Panozzo's feature-preserving octree hex meshing code (notes
// ../shared/reference/matching-and-quality.md, section 2): each CV to one node, closed
// curves split by pseudo-corners, each curve piece to a shortest path of boundary edges
// whose cost grows with the distance to the curve (the notes' |e| (1 + a (d/h)^2)), nodes of
// finished chains blocked for the later ones, chain nodes spread along the curve by arc
// length; then a rip-up and retry of the curves left without a chain (RetryFailed).
// Simplified: no state-expanded search against three chain nodes on one quad (they are
// counted instead), no local refinement when a chain cannot be found (warned instead), and
// curves far shorter than the mesh edges get no chain of two or more edges (Crowded).
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <queue>
#include <string>
#include <utility>

#include "core/geometry/vec3.h"
#include "core/match/match_internal.h"
#include "core/mesh/node_constraints.h"

namespace hex::match::internal {
namespace {

using geometry::Dot;
using geometry::Length;
using geometry::Sub;
using mesh::NodeKind;

constexpr double kInf = std::numeric_limits<double>::infinity();

double PointSegmentDistance(const Vec3& p, const Vec3& a, const Vec3& b) {
  Vec3 ab = Sub(b, a), ap = Sub(p, a);
  double l2 = Dot(ab, ab);
  double t = l2 > 0 ? std::clamp(Dot(ap, ab) / l2, 0.0, 1.0) : 0.0;
  Vec3 q{a[0] + t * ab[0] - p[0], a[1] + t * ab[1] - p[1], a[2] + t * ab[2] - p[2]};
  return Length(q);
}

/** The point at arc length `at` along polyline q. */
Vec3 PointAtLength(const std::vector<Vec3>& q, double at) {
  for (std::size_t i = 0; i + 1 < q.size(); ++i) {
    double l = Length(Sub(q[i + 1], q[i]));
    if (at <= l || i + 2 == q.size()) {
      double t = l > 0 ? std::clamp(at / l, 0.0, 1.0) : 0.0;
      return {q[i][0] + t * (q[i + 1][0] - q[i][0]), q[i][1] + t * (q[i + 1][1] - q[i][1]),
              q[i][2] + t * (q[i + 1][2] - q[i][2])};
    }
    at -= l;
  }
  return q.back();
}

double PolylineLength(const std::vector<Vec3>& q) {
  double l = 0;
  for (std::size_t i = 0; i + 1 < q.size(); ++i) l += Length(Sub(q[i + 1], q[i]));
  return l;
}

/** The points of curve vertices [b, e) (indices into f.curve_vertices). */
std::vector<Vec3> Polyline(const Surface& s, const features::Features& f, uint32_t b, uint32_t e) {
  std::vector<Vec3> q;
  q.reserve(e - b);
  for (uint32_t i = b; i < e; ++i) q.push_back(geometry::Point(s, f.curve_vertices[i]));
  return q;
}

/** Working state of the capture. */
struct Work {
  const BoundaryGraph& g;
  const std::vector<Vec3>& prelim;
  const std::vector<int32_t>& vote;  ///< #Q SF of each quad's centroid target (QuadVotes)
  const MatchOptions& o;
  PointGrid grid;
  Capture cap;
  std::vector<uint8_t> fragment;   ///< #B 1 on a boundary component of < kFragmentNodes nodes
  std::vector<double> dist, cost;  ///< #B scratch (kInf when untouched)
  std::vector<int32_t> prev;       ///< #B scratch
  std::vector<uint32_t> touched;
};

/** The unclaimed node whose preliminary target is nearest p, no farther from p than twice
 *  its own edge length (a CV with no node that close stays unplaced rather than pulling a
 *  far node over); -1 when there is none. Preferred in this order: a node of valence >=
 *  min_valence off a fragment, any node off a fragment, then fragment nodes the same way
 *  (a CV on a core piece of one or two cells would leave every curve at it without a
 *  chain: u_block lost 6 of its 24 curves so). The search grows to 16 cells of the point
 *  grid. */
int32_t NearestFreeNode(Work& w, const Vec3& p, uint32_t min_valence) {
  for (double r = w.grid.cell; r <= 16 * w.grid.cell; r *= 2) {
    int32_t best[4] = {-1, -1, -1, -1};
    double bd[4] = {kInf, kInf, kInf, kInf};
    Vec3 lo{p[0] - r, p[1] - r, p[2] - r}, hi{p[0] + r, p[1] + r, p[2] + r};
    VisitBox(w.grid, lo, hi, [&](uint32_t v) {
      if (w.cap.kind[v] != static_cast<uint8_t>(NodeKind::kFree)) return;
      double d = Length(Sub(w.prelim[v], p));
      if (d > 2 * w.g.h[v]) return;
      int k = (w.g.adj_off[v + 1] - w.g.adj_off[v] >= min_valence ? 0 : 1) + 2 * w.fragment[v];
      if (d < bd[k] || (d == bd[k] && static_cast<int32_t>(v) < best[k])) bd[k] = d, best[k] = v;
    });
    if (best[0] >= 0 && bd[0] <= r) return best[0];
    if (r * 2 > 16 * w.grid.cell)
      for (int32_t b : best)
        if (b >= 0) return b;
  }
  return -1;
}

/** Marks the nodes of boundary components with fewer than kFragmentNodes nodes. */
std::vector<uint8_t> Fragments(const BoundaryGraph& g) {
  constexpr std::size_t kFragmentNodes = 64;
  std::vector<int32_t> comp(g.NodeCount(), -1);
  std::vector<uint8_t> fragment(g.NodeCount(), 0);
  std::vector<uint32_t> members;
  for (uint32_t seed = 0; seed < g.NodeCount(); ++seed) {
    if (comp[seed] >= 0) continue;
    members.assign(1, seed);
    comp[seed] = static_cast<int32_t>(seed);
    for (std::size_t i = 0; i < members.size(); ++i)
      for (uint32_t e = g.adj_off[members[i]]; e < g.adj_off[members[i] + 1]; ++e)
        if (comp[g.adj[e]] < 0) comp[g.adj[e]] = static_cast<int32_t>(seed), members.push_back(g.adj[e]);
    if (members.size() < kFragmentNodes)
      for (uint32_t v : members) fragment[v] = 1;
  }
  return fragment;
}

/** Curves ending at each CV (a closed curve through it counts twice). */
std::vector<uint32_t> CurvesAtCorners(const features::Features& f) {
  std::vector<uint32_t> n(f.corners.size(), 0);
  auto bump = [&](uint32_t vtx) {
    auto it = std::lower_bound(f.corners.begin(), f.corners.end(), vtx);
    if (it != f.corners.end() && *it == vtx) ++n[it - f.corners.begin()];
  };
  for (std::size_t c = 0; c + 1 < f.curve_offsets.size(); ++c) {
    bump(f.curve_vertices[f.curve_offsets[c]]);
    bump(f.curve_vertices[f.curve_offsets[c + 1] - 1]);
  }
  return n;
}

void PlaceCorners(Work& w, const Surface& s, const features::Features& f) {
  std::vector<uint32_t> valence = CurvesAtCorners(f);
  w.cap.corner_node.assign(f.corners.size(), -1);
  for (std::size_t c = 0; c < f.corners.size(); ++c) {
    Vec3 p = geometry::Point(s, f.corners[c]);
    int32_t v = NearestFreeNode(w, p, valence[c]);
    if (v < 0) continue;
    w.cap.corner_node[c] = v;
    w.cap.kind[v] = static_cast<uint8_t>(NodeKind::kCorner);
    w.cap.id[v] = static_cast<uint32_t>(c);
    w.cap.point[v] = p;
  }
}

void ResetScratch(Work& w) {
  for (uint32_t v : w.touched) w.dist[v] = w.cost[v] = kInf, w.prev[v] = -1;
  w.touched.clear();
}

/** Distance from each node's preliminary target to polyline q, for nodes within r of it
 *  (others stay kInf). Long segments are cut into parts of at most one grid cell; the parts
 *  go in runs spanning about r, with one box query per run (padded by r) instead of one per
 *  part: a part's padded box is (1 + 2 r / cell)^3 grid cells, and r is up to 8 cells here
 *  or more where the adaptive mesh is coarser than the grid's cell, so the per-part queries
 *  made this 85 % of nonmanifold_scad_example017's 93 s core stage (its margin search
 *  matches three times). Each node's distance is the minimum over the same parts as before,
 *  so the result is the same to the bit. */
void CurveDistances(Work& w, const std::vector<Vec3>& q, double r) {
  std::vector<std::array<Vec3, 2>> run;
  Vec3 lo{kInf, kInf, kInf}, hi{-kInf, -kInf, -kInf};
  auto flush = [&] {
    if (run.empty()) return;
    const Vec3 blo{lo[0] - r, lo[1] - r, lo[2] - r}, bhi{hi[0] + r, hi[1] + r, hi[2] + r};
    VisitBox(w.grid, blo, bhi, [&](uint32_t v) {
      for (const auto& [a, b] : run) {
        const double d = PointSegmentDistance(w.prelim[v], a, b);
        if (d > r || d >= w.dist[v]) continue;
        if (w.dist[v] == kInf) w.touched.push_back(v);
        w.dist[v] = d;
      }
    });
    run.clear();
    lo = {kInf, kInf, kInf};
    hi = {-kInf, -kInf, -kInf};
  };
  const double span = std::max(r, w.grid.cell);
  for (std::size_t i = 0; i + 1 < q.size(); ++i) {
    double len = Length(Sub(q[i + 1], q[i]));
    int parts = std::max(1, static_cast<int>(std::ceil(len / w.grid.cell)));
    parts = std::min(parts, 1 << 20);
    for (int k = 0; k < parts; ++k) {
      Vec3 a, b;
      for (int d = 0; d < 3; ++d) {
        a[d] = q[i][d] + (q[i + 1][d] - q[i][d]) * k / parts;
        b[d] = q[i][d] + (q[i + 1][d] - q[i][d]) * (k + 1) / parts;
        lo[d] = std::min({lo[d], a[d], b[d]});
        hi[d] = std::max({hi[d], a[d], b[d]});
      }
      run.push_back({a, b});
      if (std::max({hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]}) >= span) flush();
    }
  }
  flush();
}

/** Dijkstra from s to t over nodes with a finite curve distance that are free (or t).
 *  The path s..t, or empty. Ties break on node ids, so the answer is the same on every
 *  standard library. */
std::vector<uint32_t> ShortestChain(Work& w, uint32_t s, uint32_t t) {
  using Item = std::pair<double, uint32_t>;
  std::priority_queue<Item, std::vector<Item>, std::greater<Item>> heap;
  w.cost[s] = 0;
  heap.push({0, s});
  while (!heap.empty()) {
    auto [c, u] = heap.top();
    heap.pop();
    if (c > w.cost[u]) continue;
    if (u == t) break;
    for (uint32_t e = w.g.adj_off[u]; e < w.g.adj_off[u + 1]; ++e) {
      uint32_t v = w.g.adj[e];
      if (w.dist[v] == kInf) continue;
      if (v != t && w.cap.kind[v] != static_cast<uint8_t>(NodeKind::kFree)) continue;
      double hm = 0.5 * (w.g.h[u] + w.g.h[v]);
      double dm = 0.5 * (w.dist[u] + w.dist[v]) / (hm > 0 ? hm : 1);
      double nc = c + Length(Sub(w.g.pos[v], w.g.pos[u])) * (1 + w.o.curve_weight * dm * dm);
      if (nc < w.cost[v]) {
        w.cost[v] = nc;
        w.prev[v] = static_cast<int32_t>(u);
        heap.push({nc, v});
      }
    }
  }
  std::vector<uint32_t> path;
  if (w.cost[t] == kInf) return path;
  for (int32_t v = static_cast<int32_t>(t); v >= 0; v = w.prev[v]) path.push_back(v);
  std::reverse(path.begin(), path.end());
  return path;
}

bool Adjacent(const BoundaryGraph& g, uint32_t a, uint32_t b) {
  return std::binary_search(g.adj.begin() + g.adj_off[a], g.adj.begin() + g.adj_off[a + 1], b);
}

/** Cuts detours: where path[i] and path[j] (j <= i + 3) share an edge, the nodes between
 *  go (the cost may prefer walking around a quad near the curve, which would put all four
 *  of its nodes on the curve). */
void Shortcut(const BoundaryGraph& g, std::vector<uint32_t>& path) {
  std::vector<uint32_t> out;
  for (std::size_t i = 0; i < path.size();) {
    out.push_back(path[i]);
    std::size_t next = i + 1;
    for (std::size_t j = std::min(i + 3, path.size() - 1); j >= i + 2 && j > i; --j)
      if (Adjacent(g, path[i], path[j])) {
        next = j;
        break;
      }
    i = next;
  }
  path.swap(out);
}

/** Claims the chain's inner nodes for curve c, spread along q by arc length. */
void ClaimChain(Work& w, const std::vector<uint32_t>& path, const std::vector<Vec3>& q, uint32_t c) {
  std::vector<double> at(path.size(), 0);
  for (std::size_t i = 1; i < path.size(); ++i)
    at[i] = at[i - 1] + Length(Sub(w.g.pos[path[i]], w.g.pos[path[i - 1]]));
  double total = PolylineLength(q), chain = at.back() > 0 ? at.back() : 1;
  for (std::size_t i = 1; i + 1 < path.size(); ++i) {
    uint32_t v = path[i];
    w.cap.kind[v] = static_cast<uint8_t>(NodeKind::kCurve);
    w.cap.id[v] = c;
    w.cap.point[v] = PointAtLength(q, total * at[i] / chain);
  }
  for (std::size_t i = 0; i + 1 < path.size(); ++i) {
    w.cap.chain_edges.push_back(EdgeKey(path[i], path[i + 1]));
    w.cap.chain_curve.push_back(c);
  }
}

/** True when the chain's nodes would sit closer along the curve than kMinSpacing of their
 *  edge length: a curve much shorter than the mesh edges gets a chain of two or more edges
 *  squeezed onto it, and the quads along it fold. Such a curve is left to the surface
 *  projection. */
bool Crowded(const Work& w, const std::vector<uint32_t>& path, const std::vector<Vec3>& q) {
  constexpr double kMinSpacing = 0.25;
  if (path.size() <= 2) return false;
  double h = 0;
  for (uint32_t v : path) h += w.g.h[v];
  h /= static_cast<double>(path.size());
  return PolylineLength(q) / static_cast<double>(path.size() - 1) < kMinSpacing * h;
}

/** Finds and claims the chain of one curve piece between nodes s and t; false if none. */
bool TracePiece(Work& w, const std::vector<Vec3>& q, uint32_t s, uint32_t t, uint32_t c) {
  double r = 2 * std::max(w.g.h[s], w.g.h[t]);
  for (int attempt = 0; attempt < 3; ++attempt, r *= 2) {
    ResetScratch(w);
    CurveDistances(w, q, r);
    for (uint32_t v : {s, t})
      if (w.dist[v] == kInf) w.dist[v] = r, w.touched.push_back(v);
    std::vector<uint32_t> path = ShortestChain(w, s, t);
    if (!path.empty()) {
      Shortcut(w.g, path);
      if (Crowded(w, path, q)) break;
      ClaimChain(w, path, q, c);
      ResetScratch(w);
      return true;
    }
  }
  ResetScratch(w);
  return false;
}

/** Node of curve vertex `vtx`: its CV node, or a new pseudo-corner (kCurve) near it. */
int32_t EndNode(Work& w, const Surface& s, const features::Features& f, uint32_t vtx, uint32_t c) {
  auto it = std::lower_bound(f.corners.begin(), f.corners.end(), vtx);
  if (it != f.corners.end() && *it == vtx) return w.cap.corner_node[it - f.corners.begin()];
  Vec3 p = geometry::Point(s, vtx);
  int32_t v = NearestFreeNode(w, p, 2);
  if (v < 0) return -1;
  w.cap.kind[v] = static_cast<uint8_t>(NodeKind::kCurve);
  w.cap.id[v] = c;
  w.cap.point[v] = p;
  return v;
}

/** Traces curve c (closed curves in two pieces, split at their middle vertex). */
bool TraceCurve(Work& w, const Surface& s, const features::Features& f, uint32_t c) {
  uint32_t b = f.curve_offsets[c], e = f.curve_offsets[c + 1];
  std::vector<uint32_t> cut = {b, e - 1};
  if (f.curve_closed[c] || f.curve_vertices[b] == f.curve_vertices[e - 1]) cut = {b, b + (e - 1 - b) / 2, e - 1};
  if (cut.size() == 3 && (cut[1] == b || cut[1] == e - 1)) return false;
  std::vector<int32_t> node;
  for (std::size_t k = 0; k < cut.size(); ++k) {
    if (k + 1 == cut.size() && f.curve_vertices[cut[k]] == f.curve_vertices[cut[0]]) {
      node.push_back(node[0]);
      continue;
    }
    node.push_back(EndNode(w, s, f, f.curve_vertices[cut[k]], c));
    if (node.back() < 0) return false;
  }
  bool ok = true;
  for (std::size_t k = 0; k + 1 < cut.size(); ++k) {
    const std::vector<Vec3> q = Polyline(s, f, cut[k], cut[k + 1] + 1);
    ok = TracePiece(w, q, node[k], node[k + 1], c) && ok;
  }
  return ok;
}

/** Frees the nodes and chain edges of the curves marked in `drop` (CV nodes stay). */
void Unclaim(Capture& cap, const std::vector<uint8_t>& drop) {
  for (std::size_t v = 0; v < cap.kind.size(); ++v)
    if (cap.kind[v] == static_cast<uint8_t>(NodeKind::kCurve) && drop[cap.id[v]])
      cap.kind[v] = static_cast<uint8_t>(NodeKind::kFree), cap.id[v] = 0, cap.point[v] = Vec3{0, 0, 0};
  std::size_t k = 0;
  for (std::size_t i = 0; i < cap.chain_edges.size(); ++i)
    if (!drop[cap.chain_curve[i]])
      cap.chain_edges[k] = cap.chain_edges[i], cap.chain_curve[k++] = cap.chain_curve[i];
  cap.chain_edges.resize(k);
  cap.chain_curve.resize(k);
}

/** True when curves c and d end at a common vertex (a CV). */
bool SharesEnd(const features::Features& f, uint32_t c, uint32_t d) {
  const uint32_t ec[2] = {f.curve_vertices[f.curve_offsets[c]], f.curve_vertices[f.curve_offsets[c + 1] - 1]};
  const uint32_t ed[2] = {f.curve_vertices[f.curve_offsets[d]], f.curve_vertices[f.curve_offsets[d + 1] - 1]};
  for (uint32_t x : ec)
    for (uint32_t y : ed)
      if (x == y) return true;
  return false;
}

/** Quads whose own SF vote differs from their patch's majority with the chains found so far
 *  (LabelComponents): a patch merged where a chain is missing adds hundreds. */
std::size_t Disagreeing(const Work& w) {
  std::vector<uint64_t> edges = w.cap.chain_edges;
  std::sort(edges.begin(), edges.end());
  return LabelComponents(w.g, edges, w.vote, nullptr);
}

/** Rip-up and retry. A curve without a chain is often walled off by the chains of curves
 *  traced before it (anchor, joint). For each such curve, the curves with chain nodes within
 *  4 edge lengths of it are unclaimed, it is traced first (with the failed curves sharing a
 *  CV with it) and they after it. The result is kept only when the curves with chains are
 *  longer in total than before and no more quads disagree with their patch's SF (give or
 *  take 2 %): on mech_test, trading one short curve's chain for two others merged the top
 *  face with a boss's wall, and 1,868 buffer hexes stayed folded. */
void RetryFailed(Work& w, const Surface& s, const features::Features& f, std::vector<uint8_t>& ok) {
  const std::size_t nc = f.CurveCount();
  std::vector<uint8_t> drop(nc, 0);
  // Disagreeing quads of the chains as they stand, computed once and then carried: a kept
  // retry sets it, an undone one leaves it.
  constexpr std::size_t kUnknown = std::numeric_limits<std::size_t>::max();
  std::size_t disagree = kUnknown;
  std::vector<double> length(nc, 0);
  for (uint32_t c = 0; c < nc; ++c)
    length[c] = PolylineLength(Polyline(s, f, f.curve_offsets[c], f.curve_offsets[c + 1]));
  for (uint32_t c = 0; c < nc; ++c) {
    if (ok[c]) continue;
    const std::vector<Vec3> q = Polyline(s, f, f.curve_offsets[c], f.curve_offsets[c + 1]);
    ResetScratch(w);
    CurveDistances(w, q, 8 * w.grid.cell);
    std::vector<uint32_t> blockers, partners;
    for (uint32_t v : w.touched)
      if (w.cap.kind[v] == static_cast<uint8_t>(NodeKind::kCurve) && w.dist[v] <= 4 * w.g.h[v])
        blockers.push_back(w.cap.id[v]);
    ResetScratch(w);
    // Failed curves sharing a CV with c are traced right after it: joint's curves 15 and 16
    // both end at CV 9, three of whose four neighbours curve 13 took.
    for (uint32_t d = 0; d < nc; ++d)
      if (d != c && !ok[d] && SharesEnd(f, c, d)) partners.push_back(d);
    std::sort(blockers.begin(), blockers.end());
    blockers.erase(std::unique(blockers.begin(), blockers.end()), blockers.end());
    blockers.erase(std::remove_if(blockers.begin(), blockers.end(),
                                  [&](uint32_t b) {
                                    return b == c || std::find(partners.begin(), partners.end(), b) != partners.end();
                                  }),
                   blockers.end());
    if (blockers.empty()) continue;  // nothing walls it off: tracing it again would fail again
    std::vector<uint32_t> redo = {c};
    redo.insert(redo.end(), partners.begin(), partners.end());
    redo.insert(redo.end(), blockers.begin(), blockers.end());
    double before = 0, after = 0;
    for (uint32_t b : redo) before += ok[b] ? length[b] : 0, drop[b] = 1;
    Capture saved = w.cap;
    if (disagree == kUnknown) disagree = Disagreeing(w);
    Unclaim(w.cap, drop);
    std::vector<uint8_t> now(redo.size(), 0);
    for (std::size_t i = 0; i < redo.size(); ++i)
      if ((now[i] = TraceCurve(w, s, f, redo[i]))) after += length[redo[i]];
    for (uint32_t b : redo) drop[b] = 0;
    // A few quads either way are the rerouted chains; a merged patch is hundreds.
    const double slack = std::max(8.0, 0.02 * static_cast<double>(disagree));
    const std::size_t now_disagree = after > before * (1 + 1e-9) ? Disagreeing(w) : kUnknown;
    if (now_disagree != kUnknown && static_cast<double>(now_disagree) <= static_cast<double>(disagree) + slack) {
      for (std::size_t i = 0; i < redo.size(); ++i) ok[redo[i]] = now[i];
      disagree = now_disagree;
    } else {
      w.cap = std::move(saved);
    }
  }
}

/** Sorts the chain edges by key (with their curves); chains never share an edge. */
void SortChainEdges(Capture& cap) {
  std::vector<std::pair<uint64_t, uint32_t>> e(cap.chain_edges.size());
  for (std::size_t i = 0; i < e.size(); ++i) e[i] = {cap.chain_edges[i], cap.chain_curve[i]};
  std::sort(e.begin(), e.end());
  for (std::size_t i = 0; i < e.size(); ++i) cap.chain_edges[i] = e[i].first, cap.chain_curve[i] = e[i].second;
}

double MedianEdge(const BoundaryGraph& g) {
  std::vector<double> h = g.h;
  if (h.empty()) return 1;
  std::nth_element(h.begin(), h.begin() + h.size() / 2, h.end());
  return h[h.size() / 2] > 0 ? h[h.size() / 2] : 1;
}

}  // namespace

Capture CaptureFeatures(const BoundaryGraph& g, const Surface& s, const features::Features& f,
                        const std::vector<Vec3>& prelim, const std::vector<int32_t>& vote,
                        const MatchOptions& o) {
  Work w{g, prelim, vote, o, BuildPointGrid(prelim, MedianEdge(g)), {}, Fragments(g), {}, {}, {}, {}};
  std::size_t n = g.NodeCount();
  w.cap.kind.assign(n, static_cast<uint8_t>(NodeKind::kFree));
  w.cap.id.assign(n, 0);
  w.cap.point.assign(n, Vec3{0, 0, 0});
  w.dist.assign(n, kInf);
  w.cost.assign(n, kInf);
  w.prev.assign(n, -1);
  PlaceCorners(w, s, f);
  std::vector<uint8_t> ok(f.CurveCount(), 0);
  for (uint32_t c = 0; c < f.CurveCount(); ++c) ok[c] = TraceCurve(w, s, f, c);
  if (o.retry_chains) RetryFailed(w, s, f, ok);
  std::vector<uint32_t> failed;
  for (uint32_t c = 0; c < f.CurveCount(); ++c) {
    if (ok[c])
      ++w.cap.chains_ok;
    else
      failed.push_back(c);
  }
  SortChainEdges(w.cap);
  if (!failed.empty()) {
    std::string ids;
    for (std::size_t i = 0; i < failed.size() && i < 8; ++i) ids += (i ? ", " : "") + std::to_string(failed[i]);
    if (failed.size() > 8) ids += ", ...";
    w.cap.warnings.push_back({"match_chain_failed",
                              std::to_string(failed.size()) + " of " + std::to_string(f.CurveCount()) +
                                  " feature curves got no complete chain of mesh edges (curves " + ids +
                                  "); their nodes were projected onto the surface only"});
  }
  return std::move(w.cap);
}

}  // namespace hex::match::internal
