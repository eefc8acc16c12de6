// MatchBoundary: paper section 2.4 ("the corresponding mesh points of the nodes on the
// surface of the core mesh are generated as the intersection points of the normal vectors
// with the model surface ... the hexahedral elements in the surface-gap are constructed"),
// with the feature capture of capture.cpp, patch-restricted projection and fold repair.
#include "core/match/match.h"

#include <algorithm>
#include <cmath>
#include <exception>
#include <limits>
#include <new>
#include <string>
#include <utility>

#include "core/geometry/vec3.h"
#include "core/match/match_internal.h"
#include "core/mesh/hex_topology.h"

namespace hex::match {
namespace {

using geometry::Length;
using geometry::Sub;
using internal::BoundaryGraph;
using internal::Capture;
using internal::Target;
using internal::Vec3;
using mesh::NodeKind;

MatchResult Fail(Status st, std::string message) {
  MatchResult r;
  r.status = st;
  r.message = std::move(message);
  return r;
}

constexpr double kCleanShare = 0.5;  ///< a patch whose quads vote less than this for its SF is unclear
/// A connected group of quads in a patch voting for another SF keeps that SF when it has at
/// least kMinGroup quads and kGroupShare of the patch's.
constexpr std::size_t kMinGroup = 16;
constexpr double kGroupShare = 0.05;

/** Every boundary node's unrestricted target (whole surface). */
std::vector<Target> PreliminaryTargets(const BoundaryGraph& g, const Surface& s,
                                       const geometry::Bvh& bvh, const MatchOptions& o) {
  std::vector<Target> t(g.NodeCount());
  for (std::size_t i = 0; i < t.size(); ++i)
    t[i] = internal::ProjectNode(bvh, s, nullptr, g.pos[i], g.normal[i], g.h[i], o);
  return t;
}

}  // namespace

namespace internal {

std::vector<int32_t> QuadVotes(const BoundaryGraph& g, const std::vector<Vec3>& pre,
                               const features::Features& f, const geometry::Bvh& bvh) {
  std::vector<int32_t> vote(g.QuadCount(), -1);
  for (std::size_t q = 0; q < g.QuadCount(); ++q) {
    Vec3 c{0, 0, 0};
    for (int k = 0; k < 4; ++k)
      for (int d = 0; d < 3; ++d) c[d] += 0.25 * pre[g.quads[4 * q + k]][d];
    geometry::ClosestHit h = bvh.Closest(c);
    if (h.triangle >= 0) vote[q] = static_cast<int32_t>(f.surface_id[h.triangle]);
  }
  return vote;
}

std::size_t LabelComponents(const BoundaryGraph& g, const std::vector<uint64_t>& chain_edges,
                            const std::vector<int32_t>& vote, std::vector<int32_t>* label) {
  const std::size_t nq = g.QuadCount();
  std::vector<uint8_t> in_patch(nq, 0), in_group(label ? nq : 0, 0);
  if (label) label->assign(nq, -1);
  std::size_t disagree = 0;
  std::vector<uint32_t> stack, members, group;
  std::vector<int32_t> votes;
  // The quads reached from seed across edges that are not chain edges, onto quads `accept`
  // takes; each marked in `seen` once.
  auto flood = [&](uint32_t seed, std::vector<uint8_t>& seen, auto&& accept, std::vector<uint32_t>& out) {
    out.clear();
    stack.assign(1, seed);
    seen[seed] = 1;
    while (!stack.empty()) {
      const uint32_t q = stack.back();
      stack.pop_back();
      out.push_back(q);
      for (int k = 0; k < 4; ++k) {
        const uint32_t a = g.quads[4 * q + k], b = g.quads[4 * q + (k + 1) % 4];
        if (std::binary_search(chain_edges.begin(), chain_edges.end(), EdgeKey(a, b))) continue;
        const int64_t o = QuadAcross(g, q, a, b);
        if (o >= 0 && !seen[o] && accept(static_cast<uint32_t>(o)))
          seen[o] = 1, stack.push_back(static_cast<uint32_t>(o));
      }
    }
  };
  for (uint32_t seed = 0; seed < nq; ++seed) {
    if (in_patch[seed]) continue;
    flood(seed, in_patch, [](uint32_t) { return true; }, members);
    votes.clear();
    for (uint32_t q : members) votes.push_back(vote[q]);
    std::sort(votes.begin(), votes.end());
    int32_t best = -1;
    std::size_t best_n = 0, voting = 0;
    for (std::size_t i = 0; i < votes.size();) {
      std::size_t j = i;
      while (j < votes.size() && votes[j] == votes[i]) ++j;
      if (votes[i] >= 0) voting += j - i;
      if (votes[i] >= 0 && j - i > best_n) best = votes[i], best_n = j - i;
      i = j;
    }
    disagree += voting - best_n;
    if (best_n < kCleanShare * members.size()) best = -1;
    if (!label) continue;
    for (uint32_t q : members) (*label)[q] = best;
    if (voting == best_n) continue;
    // A large connected group voting for one other SF is a patch merged in where a curve got
    // no chain (joint: 197 of 798 quads): it keeps its own SF instead of being sent onto the
    // majority's (quads with nodes in both then project onto the whole surface).
    const std::size_t min_group = std::max<std::size_t>(kMinGroup, kGroupShare * members.size());
    for (uint32_t q0 : members) {
      if (vote[q0] < 0 || vote[q0] == best || in_group[q0]) continue;
      flood(q0, in_group, [&](uint32_t o) { return vote[o] == vote[q0]; }, group);
      if (group.size() >= min_group)
        for (uint32_t q : group) (*label)[q] = vote[q0];
    }
  }
  return disagree;
}

}  // namespace internal

namespace {

/** The SF every quad at node v lies on, or -1 when they disagree or are unclear. */
int32_t NodePatch(const BoundaryGraph& g, const std::vector<int32_t>& label, uint32_t v) {
  int32_t sf = -2;
  for (uint32_t e = g.nq_off[v]; e < g.nq_off[v + 1]; ++e) {
    int32_t l = label[g.nq[e]];
    if (l < 0 || (sf != -2 && l != sf)) return -1;
    sf = l;
  }
  return sf < 0 ? -1 : sf;
}

/** Targets of all outer nodes: CV and CL from the capture, the rest on their patch. */
std::vector<Target> FinalTargets(const BoundaryGraph& g, const Capture& cap, const std::vector<int32_t>& label,
                                 const std::vector<Target>& pre, const Surface& s, const features::Features& f,
                                 internal::PatchIndex& patches, const MatchOptions& o, MatchStats* st) {
  std::vector<Target> t(g.NodeCount());
  for (uint32_t v = 0; v < g.NodeCount(); ++v) {
    if (cap.kind[v] != static_cast<uint8_t>(NodeKind::kFree)) {
      t[v].point = cap.point[v];
      t[v].kind = cap.kind[v];
      t[v].id = cap.id[v];
      continue;
    }
    int32_t sf = NodePatch(g, label, v);
    if (sf >= 0) {
      const geometry::Bvh& pb = internal::PatchBvh(patches, static_cast<uint32_t>(sf));
      t[v] = internal::ProjectNode(pb, s, patches.triangles[sf].data(), g.pos[v], g.normal[v], g.h[v], o);
      // A patch much farther than the surface itself is a wrong label (two patches merged
      // where a feature curve got no chain): the node goes to the surface instead.
      if (t[v].triangle >= 0 &&
          Length(Sub(t[v].point, g.pos[v])) > 2 * Length(Sub(pre[v].point, g.pos[v])) + g.h[v])
        t[v].triangle = -1;
    }
    if (sf < 0 || t[v].triangle < 0) {
      t[v] = pre[v];
      ++st->unrestricted;
    }
    t[v].kind = static_cast<uint8_t>(NodeKind::kSurface);
    t[v].id = t[v].triangle >= 0 ? f.surface_id[t[v].triangle] : 0;
    ++st->nodes_projected;
    ++(t[v].by_ray ? st->by_ray : st->by_closest);
  }
  return t;
}

/** 1 for the quads with two chain edges of one curve (3 of their nodes on that curve). */
std::vector<uint8_t> ThreeOnQuad(const BoundaryGraph& g, const Capture& cap) {
  std::vector<uint8_t> n(g.QuadCount(), 0);
  for (std::size_t q = 0; q < g.QuadCount(); ++q) {
    std::vector<uint32_t> curves;
    for (int k = 0; k < 4; ++k) {
      uint64_t key = internal::EdgeKey(g.quads[4 * q + k], g.quads[4 * q + (k + 1) % 4]);
      auto it = std::lower_bound(cap.chain_edges.begin(), cap.chain_edges.end(), key);
      if (it != cap.chain_edges.end() && *it == key) curves.push_back(cap.chain_curve[it - cap.chain_edges.begin()]);
    }
    std::sort(curves.begin(), curves.end());
    n[q] = std::adjacent_find(curves.begin(), curves.end()) != curves.end();
  }
  return n;
}

/** Core plus buffer layer, and the node constraints. */
void Assemble(const HexMesh& core, const BoundaryGraph& g, const std::vector<Target>& t, MatchResult* r) {
  HexMesh& m = r->mesh;
  std::size_t n0 = core.NodeCount(), nb = g.NodeCount();
  m.positions = core.positions;
  m.positions.reserve(3 * (n0 + nb));
  for (const Target& x : t) m.positions.insert(m.positions.end(), x.point.begin(), x.point.end());
  m.hexes = core.hexes;
  m.level = core.level;
  m.level.resize(core.HexCount(), 0);
  m.origin.assign(core.HexCount(), static_cast<uint8_t>(HexOrigin::kCore));
  m.templ = core.templ;  // buffer hexes: 0 (a plain cell, from no grid template)
  if (!m.templ.empty()) m.templ.resize(core.HexCount() + g.QuadCount(), 0);
  for (std::size_t q = 0; q < g.QuadCount(); ++q) {
    for (int k = 0; k < 4; ++k) m.hexes.push_back(g.node_of[g.quads[4 * q + k]]);
    for (int k = 0; k < 4; ++k) m.hexes.push_back(static_cast<uint32_t>(n0 + g.quads[4 * q + k]));
    m.level.push_back(static_cast<uint8_t>(g.quad_level[q]));
    m.origin.push_back(static_cast<uint8_t>(HexOrigin::kBuffer));
  }
  r->constraints.kind.assign(n0 + nb, static_cast<uint8_t>(NodeKind::kFree));
  r->constraints.id.assign(n0 + nb, 0);
  for (std::size_t v = 0; v < nb; ++v) {
    r->constraints.kind[n0 + v] = t[v].kind;
    r->constraints.id[n0 + v] = t[v].id;
  }
}

/** Fold repair; fills the fold counts and a warning for what is left. */
void RepairFolds(const BoundaryGraph& g, const Surface& s, const features::Features& f,
                 internal::PatchIndex& patches, const MatchOptions& o, std::vector<Target>& t,
                 MatchResult* r) {
  r->stats.folds_before_repair = internal::FoldedQuads(g, t).size();
  std::vector<uint32_t> bad = internal::RepairFolds(g, s, f, patches, o.repair_rounds, t);
  r->stats.unrepaired_folds = bad.size();
  if (!bad.empty())
    r->warnings.push_back({"match_folds", std::to_string(bad.size()) + " of " + std::to_string(g.QuadCount()) +
                                              " buffer hexes still have a corner Jacobian <= 0 after " +
                                              std::to_string(o.repair_rounds) +
                                              " repair rounds (left to the quality stage)"});
}

MatchResult Match(const HexMesh& core, const Surface& s, const features::Features& f, const geometry::Bvh& bvh,
                  const MatchOptions& o, const FractionFn& progress) {
  MatchResult r;
  auto cancelled = [&](double x) { return progress && !progress(x); };
  BoundaryGraph g = internal::BuildBoundaryGraph(core, o.normal_smoothing);
  r.stats.boundary_nodes = g.NodeCount();
  r.stats.boundary_quads = g.QuadCount();
  if (cancelled(0.1)) return Fail(Status::kCancelled, "cancelled");
  std::vector<Target> pre = PreliminaryTargets(g, s, bvh, o);
  if (cancelled(0.3)) return Fail(Status::kCancelled, "cancelled");
  std::vector<internal::Vec3> pre_points(pre.size());
  for (std::size_t i = 0; i < pre.size(); ++i) pre_points[i] = pre[i].point;
  const std::vector<int32_t> vote = internal::QuadVotes(g, pre_points, f, bvh);
  Capture cap = internal::CaptureFeatures(g, s, f, pre_points, vote, o);
  if (cancelled(0.6)) return Fail(Status::kCancelled, "cancelled");
  r.stats.cv_total = f.corners.size();
  r.stats.cv_placed = std::count_if(cap.corner_node.begin(), cap.corner_node.end(), [](int32_t v) { return v >= 0; });
  r.stats.curves = f.CurveCount();
  r.stats.cl_chains = cap.chains_ok;
  r.stats.curve_nodes = std::count(cap.kind.begin(), cap.kind.end(), static_cast<uint8_t>(NodeKind::kCurve));
  std::vector<uint8_t> three = ThreeOnQuad(g, cap);
  r.stats.three_on_quad = std::count(three.begin(), three.end(), 1);
  r.warnings = cap.warnings;
  if (r.stats.cv_placed < r.stats.cv_total)
    r.warnings.push_back({"match_cv_unplaced", std::to_string(r.stats.cv_total - r.stats.cv_placed) +
                                                   " feature corners (CV) got no mesh node"});
  std::vector<int32_t> label;
  internal::LabelComponents(g, cap.chain_edges, vote, &label);
  internal::PatchIndex patches = internal::MakePatchIndex(s, f);
  std::vector<Target> t = FinalTargets(g, cap, label, pre, s, f, patches, o, &r.stats);
  if (cancelled(0.8)) return Fail(Status::kCancelled, "cancelled");
  RepairFolds(g, s, f, patches, o, t, &r);
  Assemble(core, g, t, &r);
  return r;
}

}  // namespace

MatchResult MatchBoundary(const HexMesh& core, const Surface& s, const features::Features& f,
                          const geometry::Bvh& bvh, const MatchOptions& o, const FractionFn& progress) {
  if (core.HexCount() == 0) return Fail(Status::kEmptyInput, "the core mesh is empty: nothing to match");
  if (s.TriangleCount() == 0 || bvh.TriangleCount() == 0)
    return Fail(Status::kEmptyInput, "the surface has no triangles to match the core to");
  if (f.surface_id.size() != s.TriangleCount())
    return Fail(Status::kInternal, "features were computed for another surface (" +
                                       std::to_string(f.surface_id.size()) + " SF ids for " +
                                       std::to_string(s.TriangleCount()) + " triangles)");
  try {
    return Match(core, s, f, bvh, o, progress);
  } catch (const std::bad_alloc&) {
    return Fail(Status::kInternal, "out of memory while matching the boundary");
  }
}

}  // namespace hex::match
