// Closure of the marks over the balanced grid, then one template per leaf (see
// conforming.h).
#include "core/mesh/conforming.h"

#include <algorithm>
#include <bit>

#include "core/field/leaf_index.h"
#include "core/grid/refine.h"
#include "core/mesh/hex_topology.h"

namespace hex::mesh {
namespace {

using field::internal::LeafIndex;

/// Closure passes (each refines at least one leaf) before the loop is declared stuck.
/// Every pass refines a leaf at a level below the finest, so a grid of n leaves needs
/// fewer than n passes; in practice a handful (tests/unit/mesh_conforming_test.cpp).
constexpr std::size_t kMaxPasses = 1000;

/** Open-addressing set of non-zero 64-bit keys (membership only, so its iteration order
 *  never matters). */
class KeySet {
 public:
  explicit KeySet(std::size_t expected) {
    std::size_t cap = 64;
    while (cap < 2 * expected + 64) cap *= 2;
    slots_.assign(cap, 0);
  }
  bool Contains(uint64_t key) const {
    for (std::size_t i = Hash(key);; i = (i + 1) & (slots_.size() - 1)) {
      if (slots_[i] == key) return true;
      if (slots_[i] == 0) return false;
    }
  }
  /// True when the key was not in the set.
  bool Insert(uint64_t key) {
    if (2 * (size_ + 1) > slots_.size()) Grow();
    for (std::size_t i = Hash(key);; i = (i + 1) & (slots_.size() - 1)) {
      if (slots_[i] == key) return false;
      if (slots_[i] == 0) {
        slots_[i] = key;
        ++size_;
        return true;
      }
    }
  }

 private:
  std::size_t Hash(uint64_t k) const {
    k ^= k >> 33;
    k *= 0xff51afd7ed558ccdULL;
    k ^= k >> 33;
    return static_cast<std::size_t>(k) & (slots_.size() - 1);
  }
  void Grow() {
    std::vector<uint64_t> old = std::move(slots_);
    slots_.assign(old.size() * 2, 0);
    size_ = 0;
    for (uint64_t k : old)
      if (k) Insert(k);
  }
  std::vector<uint64_t> slots_;
  std::size_t size_ = 0;
};

uint64_t VertexKey(int level, int64_t i, int64_t j, int64_t k) {
  return LeafIndex::Key(level, i, j, k);
}

/** Marks from the tree: the corners of every refined cell, at its level. Refined cells
 *  are the parents of the cells one level finer, leaves or refined, finest level first. */
KeySet RefinedCorners(const grid::Grid& g) {
  int finest = 0;
  for (const grid::GridCell& c : g.cells) finest = std::max<int>(finest, c.level);
  std::vector<std::vector<uint64_t>> cells(finest + 1);  // packed (i, j, k) per level
  for (const grid::GridCell& c : g.cells)
    if (c.level > 0) cells[c.level].push_back(LeafIndex::Key(0, c.ijk[0], c.ijk[1], c.ijk[2]));
  KeySet marks(g.cells.size() / 3 + 16);
  for (int m = finest; m >= 1; --m) {
    std::vector<uint64_t> parents;
    parents.reserve(cells[m].size() / 8 + 1);
    for (uint64_t key : cells[m]) {
      int64_t i = ((key >> 40) & 0xfffff) - 1, j = ((key >> 20) & 0xfffff) - 1,
              k = (key & 0xfffff) - 1;
      parents.push_back(LeafIndex::Key(0, i / 3, j / 3, k / 3));
    }
    std::sort(parents.begin(), parents.end());
    parents.erase(std::unique(parents.begin(), parents.end()), parents.end());
    for (uint64_t key : parents) {
      int64_t i = ((key >> 40) & 0xfffff) - 1, j = ((key >> 20) & 0xfffff) - 1,
              k = (key & 0xfffff) - 1;
      for (const auto& c : kHexCorner)
        marks.Insert(VertexKey(m - 1, i + c[0], j + c[1], k + c[2]));
    }
    cells[m - 1].insert(cells[m - 1].end(), parents.begin(), parents.end());
    cells[m].clear();
    cells[m].shrink_to_fit();
  }
  return marks;
}

uint8_t PatternOf(const grid::GridCell& c, const KeySet& marks) {
  uint8_t p = 0;
  for (int k = 0; k < 8; ++k)
    if (marks.Contains(VertexKey(c.level, c.ijk[0] + kHexCorner[k][0],
                                 c.ijk[1] + kHexCorner[k][1], c.ijk[2] + kHexCorner[k][2])))
      p |= static_cast<uint8_t>(1u << k);
  return p;
}

/** The level-(L-1) leaves whose closed box holds vertex v of level L (a balanced grid has
 *  no coarser leaf there when none of these is one). */
void CoarserLeavesAt(const LeafIndex& index, int level, const std::array<int64_t, 3>& v,
                     std::vector<uint32_t>* out) {
  if (level == 0) return;
  std::array<std::array<int64_t, 2>, 3> cand;
  std::array<int, 3> n{};
  for (int a = 0; a < 3; ++a) {
    cand[a][n[a]++] = v[a] / 3;
    if (v[a] % 3 == 0 && v[a] > 0) cand[a][n[a]++] = v[a] / 3 - 1;
  }
  for (int x = 0; x < n[0]; ++x)
    for (int y = 0; y < n[1]; ++y)
      for (int z = 0; z < n[2]; ++z) {
        int64_t leaf = index.Find(level - 1, cand[0][x], cand[1][y], cand[2][z]);
        if (leaf >= 0) out->push_back(static_cast<uint32_t>(leaf));
      }
}

/** Appends the level-L leaves around vertex v of level L (the cells whose closed box
 *  holds it) to *out. */
void LeavesAt(const LeafIndex& index, int level, const std::array<int64_t, 3>& v,
              std::vector<uint32_t>* out) {
  for (int d = 0; d < 8; ++d) {
    int64_t i = v[0] - (d & 1), j = v[1] - ((d >> 1) & 1), k = v[2] - ((d >> 2) & 1);
    if (i < 0 || j < 0 || k < 0) continue;
    int64_t leaf = index.Find(level, i, j, k);
    if (leaf >= 0) out->push_back(static_cast<uint32_t>(leaf));
  }
}

/** The mark closure over the leaves in `work` (then over the leaves around each mark it
 *  adds, until none is added). Adds allowed marks to *marks and *extras; leaves to refine
 *  go to *refine. */
void CloseMarks(const grid::Grid& g, const LeafIndex& index, std::vector<uint32_t> work,
                KeySet* marks, std::vector<uint64_t>* extras, std::vector<uint32_t>* refine) {
  std::vector<uint32_t> coarser, next;
  while (!work.empty()) {
    next.clear();
    for (uint32_t n : work) {
      const grid::GridCell& c = g.cells[n];
      uint8_t pattern = PatternOf(c, *marks);
      // All 8 marked is admissible, but as a refinement of the leaf, not as a template.
      if (pattern != 255 && Admissible(pattern)) continue;
      uint8_t target = ClosePattern(pattern);
      if (target == 255) {
        refine->push_back(n);
        continue;
      }
      for (int k = 0; k < 8; ++k) {
        if (!((target & ~pattern) >> k & 1)) continue;
        std::array<int64_t, 3> v = {c.ijk[0] + kHexCorner[k][0], c.ijk[1] + kHexCorner[k][1],
                                    c.ijk[2] + kHexCorner[k][2]};
        coarser.clear();
        CoarserLeavesAt(index, c.level, v, &coarser);
        if (!coarser.empty()) {
          refine->insert(refine->end(), coarser.begin(), coarser.end());
          continue;
        }
        uint64_t key = VertexKey(c.level, v[0], v[1], v[2]);
        if (marks->Insert(key)) {
          extras->push_back(key);
          LeavesAt(index, c.level, v, &next);
        }
      }
    }
    std::sort(next.begin(), next.end());
    next.erase(std::unique(next.begin(), next.end()), next.end());
    work.swap(next);
  }
}

/** Global node numbering by exact integer position (units of finest edge / 12). */
class NodeTable {
 public:
  explicit NodeTable(std::size_t expected) {
    std::size_t cap = 64;
    while (cap < 2 * expected + 64) cap *= 2;
    slots_.assign(cap, kEmpty);
  }
  uint32_t Id(const std::array<int64_t, 3>& p) {
    if (2 * (points_.size() + 1) > slots_.size()) Grow();
    return Place(p, true);
  }
  const std::vector<std::array<int64_t, 3>>& Points() const { return points_; }

 private:
  static constexpr uint32_t kEmpty = 0xffffffffu;
  std::size_t Hash(const std::array<int64_t, 3>& p) const {
    uint64_t h = static_cast<uint64_t>(p[0]) * 0x9e3779b97f4a7c15ULL ^
                 static_cast<uint64_t>(p[1]) * 0xc2b2ae3d27d4eb4fULL ^
                 static_cast<uint64_t>(p[2]) * 0x165667b19e3779f9ULL;
    h ^= h >> 29;
    return static_cast<std::size_t>(h) & (slots_.size() - 1);
  }
  uint32_t Place(const std::array<int64_t, 3>& p, bool add) {
    for (std::size_t i = Hash(p);; i = (i + 1) & (slots_.size() - 1)) {
      if (slots_[i] == kEmpty) {
        slots_[i] = static_cast<uint32_t>(points_.size());
        if (add) points_.push_back(p);
        return slots_[i];
      }
      if (points_[slots_[i]] == p) return slots_[i];
    }
  }
  void Grow() {
    slots_.assign(slots_.size() * 2, kEmpty);
    std::vector<std::array<int64_t, 3>> pts = std::move(points_);
    points_.clear();
    points_.reserve(pts.size());
    for (const auto& p : pts) Place(p, true);
  }
  std::vector<uint32_t> slots_;
  std::vector<std::array<int64_t, 3>> points_;
};

/** Emits every leaf's template into r->mesh. False when cancelled. */
bool Emit(const grid::Grid& g, const KeySet& marks, const FractionFn& progress,
          ConformingResult* r) {
  int finest = 0;
  for (const grid::GridCell& c : g.cells) finest = std::max<int>(finest, c.level);
  NodeTable nodes(g.cells.size() * 2);
  HexMesh& m = r->mesh;
  m.hexes.reserve(g.cells.size() * 8 * 2);
  for (std::size_t n = 0; n < g.cells.size(); ++n) {
    if (progress && (n & 0xffff) == 0 && !progress(0.5 + 0.45 * n / double(g.cells.size())))
      return false;
    const grid::GridCell& c = g.cells[n];
    uint8_t pattern = PatternOf(c, marks);
    TemplateKind kind = KindOf(pattern);
    const int64_t scale = LeafIndex::Pow3(finest - c.level);
    const std::vector<TemplateHex>& hexes = TemplateElements(pattern);
    ++r->leaves_per_kind[static_cast<int>(kind)];
    r->elements_per_kind[static_cast<int>(kind)] += hexes.size();
    for (const TemplateHex& h : hexes) {
      for (const auto& p : h.p) {
        std::array<int64_t, 3> q;
        for (int a = 0; a < 3; ++a) q[a] = (kTemplateUnits * int64_t(c.ijk[a]) + p[a]) * scale;
        m.hexes.push_back(nodes.Id(q));
      }
      m.level.push_back(static_cast<uint8_t>(c.level + (h.fine ? 1 : 0)));
      m.origin.push_back(static_cast<uint8_t>(HexOrigin::kGrid));
      m.templ.push_back(static_cast<uint8_t>(kind));
    }
  }
  const double unit = g.CellSize(finest) / kTemplateUnits;
  m.positions.reserve(3 * nodes.Points().size());
  for (const auto& p : nodes.Points())
    for (int a = 0; a < 3; ++a) m.positions.push_back(g.origin[a] + static_cast<double>(p[a]) * unit);
  return true;
}

}  // namespace

ConformingResult BuildConformingGrid(grid::Grid tree, const FractionFn& progress) {
  ConformingResult r;
  std::vector<uint64_t> extras;
  for (;;) {
    if (progress && !progress(0.5 * (1.0 - 1.0 / (r.closure_passes + 2)))) {
      r.status = Status::kCancelled;
      r.message = "cancelled while closing the template marks";
      return r;
    }
    if (++r.closure_passes > kMaxPasses) {
      r.status = Status::kInternal;
      r.message = "the template closure did not settle after " + std::to_string(kMaxPasses) +
                  " passes";
      return r;
    }
    LeafIndex index = LeafIndex::Of(tree);
    KeySet marks = RefinedCorners(tree);
    for (uint64_t k : extras) marks.Insert(k);
    std::vector<uint32_t> refine, all(tree.cells.size());
    for (std::size_t n = 0; n < all.size(); ++n) all[n] = static_cast<uint32_t>(n);
    CloseMarks(tree, index, std::move(all), &marks, &extras, &refine);
    if (refine.empty()) {
      r.closure_marks = extras.size();
      if (!Emit(tree, marks, progress, &r)) {
        r = ConformingResult{};
        r.status = Status::kCancelled;
        r.message = "cancelled while building the conforming grid";
      }
      break;
    }
    std::sort(refine.begin(), refine.end());
    refine.erase(std::unique(refine.begin(), refine.end()), refine.end());
    r.closure_refined += refine.size();
    r.closure_refined += grid::RefineAndBalance(&tree, refine);
  }
  r.tree = std::move(tree);
  return r;
}

}  // namespace hex::mesh
