// Adaptive 3-refinement of the background grid: refinement, balancing and the
// refine -> re-evaluate loop over the refinement field.
//
// The loop marks incrementally: whether a leaf is marked depends on that leaf
// alone (field::MarkCells), so each round evaluates only the leaves created by
// the previous round and keeps the verdicts of the others.
#include "core/grid/refine.h"

#include <algorithm>
#include <cstdint>
#include <utility>

#include "core/field/leaf_index.h"

namespace hex::grid {
namespace {

/// Rounds of step 2 before the loop gives up. Most grids need a handful; where
/// balancing carries refinement along a crease line it advances about one
/// coarse cell per round (fan, max-level 7: 91 rounds, each cheap because only
/// new leaves are marked).
constexpr int kMaxRounds = 256;
/// Cells along an axis a level may have (the leaf index packs 20 bits per axis).
constexpr int64_t kMaxAxisCells = (int64_t(1) << 20) - 2;
/// Flag of a leaf not evaluated yet (the other bits are field::kMarkedBy*).
constexpr uint8_t kPending = 0x80;

/** Leaves by (level, ijk), with a lookup of the leaf covering a cell. */
class LeafMap {
 public:
  explicit LeafMap(const Grid& g) : index_(field::internal::LeafIndex::Of(g)) {}
  /// The leaf at level <= `level` covering cell (level, ijk), or -1 (outside
  /// the grid, or that region is refined finer than `level`).
  int64_t Covering(int level, int64_t i, int64_t j, int64_t k) const {
    if (i < 0 || j < 0 || k < 0) return -1;
    for (int m = level; m >= index_.MinLevel(); --m) {
      int64_t leaf = index_.Find(m, i, j, k);
      if (leaf >= 0) return leaf;
      i /= 3, j /= 3, k /= 3;
    }
    return -1;
  }

 private:
  field::internal::LeafIndex index_;
};

/** Replaces the leaves `cells` (ascending, unique) of *g by their children.
 * Appends the children's new indices to *children; carries *flags along (kept
 * leaves keep theirs, children get kPending) and maps the indices in *keep
 * (leaves not refined) to their new positions. */
void Refine(Grid* g, const std::vector<uint32_t>& cells, std::vector<uint32_t>* children,
            std::vector<uint8_t>* flags, std::vector<uint32_t>* keep) {
  std::vector<GridCell> out;
  out.reserve(g->cells.size() + 26 * cells.size());
  std::vector<uint8_t> out_flags;
  if (flags) out_flags.reserve(out.capacity());
  std::vector<uint32_t> remap(keep ? g->cells.size() : 0);
  std::size_t next = 0;
  for (std::size_t n = 0; n < g->cells.size(); ++n) {
    const GridCell& c = g->cells[n];
    if (keep) remap[n] = static_cast<uint32_t>(out.size());
    if (next < cells.size() && cells[next] == n) {
      ++next;
      for (int d = 0; d < 27; ++d) {
        if (children) children->push_back(static_cast<uint32_t>(out.size()));
        out.push_back({{3 * c.ijk[0] + d % 3, 3 * c.ijk[1] + (d / 3) % 3, 3 * c.ijk[2] + d / 9},
                       static_cast<uint8_t>(c.level + 1)});
        if (flags) out_flags.push_back(kPending);
      }
    } else {
      out.push_back(c);
      if (flags) out_flags.push_back((*flags)[n]);
    }
  }
  g->cells = std::move(out);
  if (flags) *flags = std::move(out_flags);
  if (keep)
    for (uint32_t& n : *keep) n = remap[n];
}

/** Leaves (ascending, unique) at least two levels coarser than a leaf of
 * `work` they touch; *finer gets the leaves of `work` that found one. */
std::vector<uint32_t> Unbalanced(const Grid& g, const LeafMap& map,
                                 const std::vector<uint32_t>& work, std::vector<uint32_t>* finer) {
  std::vector<uint32_t> out;
  for (uint32_t n : work) {
    const GridCell& c = g.cells[n];
    if (c.level < 2) continue;
    bool found = false;
    for (int d = 0; d < 27; ++d) {
      if (d == 13) continue;
      int64_t leaf = map.Covering(c.level, c.ijk[0] + d % 3 - 1, c.ijk[1] + (d / 3) % 3 - 1,
                                  c.ijk[2] + d / 9 - 1);
      if (leaf >= 0 && g.cells[leaf].level + 1 < c.level) {
        out.push_back(static_cast<uint32_t>(leaf));
        found = true;
      }
    }
    if (found && finer) finer->push_back(n);
  }
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

/** Balances *g checking the leaves `work` (the rest must be balanced already).
 * A leaf that found a too-coarse neighbour is checked again after that one is
 * refined (it may still be two levels finer than the children). */
std::size_t BalanceFrom(Grid* g, std::vector<uint32_t> work, std::vector<uint8_t>* flags) {
  std::size_t refined = 0;
  while (!work.empty()) {
    std::vector<uint32_t> finer;
    std::vector<uint32_t> coarse = Unbalanced(*g, LeafMap(*g), work, &finer);
    if (coarse.empty()) break;
    refined += coarse.size();
    work.clear();
    Refine(g, coarse, &work, flags, &finer);
    work.insert(work.end(), finer.begin(), finer.end());
  }
  return refined;
}

/** Refines `cells` of a balanced grid and balances again, checking only the
 * new leaves. Returns the number of leaves the balancing refined. */
std::size_t RefineBalanced(Grid* g, const std::vector<uint32_t>& cells,
                           std::vector<uint8_t>* flags) {
  std::vector<uint32_t> children;
  Refine(g, cells, &children, flags, nullptr);
  return BalanceFrom(g, std::move(children), flags);
}

/** Step 1: refines (and balances) until every cell is at the field's target
 * level. False when the next pass would not fit the budget (the grid is then
 * the last pass that did). */
bool RefineUpFront(const field::RefinementField& field, const field::FieldOptions& o,
                   const FractionFn& progress, AdaptiveGridResult* r) {
  for (int pass = 0; pass < o.max_level; ++pass) {
    if (progress && !progress(0.5 * pass / o.max_level)) {
      r->status = Status::kCancelled;
      r->message = "cancelled while refining the grid";
      return true;
    }
    // The field caps targets at its own max_level; o's may be lower (CapLevel).
    std::vector<int> target = field::TargetLevels(field, r->grid);
    std::vector<uint32_t> up;
    for (std::size_t n = 0; n < target.size(); ++n)
      if (std::min(target[n], o.max_level) > r->grid.cells[n].level)
        up.push_back(static_cast<uint32_t>(n));
    if (up.empty()) return true;
    if (RefinedCellCount(r->grid.cells.size(), up.size()) > o.max_cells) return false;
    Grid next = r->grid;
    RefineBalanced(&next, up, nullptr);
    if (static_cast<double>(next.cells.size()) > o.max_cells) return false;
    r->grid = std::move(next);
    r->upfront_refined += up.size();
  }
  return true;
}

/** The budget warning of a round that cannot be afforded. */
Warning BudgetWarning(const RefineRound& round, double would_have, double max_cells) {
  return {"max_cells", "adaptive refinement stopped: refining the " +
                           std::to_string(round.marked) + " marked cells would give " +
                           std::to_string(static_cast<long long>(would_have)) +
                           " cells, over --max-cells " +
                           std::to_string(static_cast<long long>(max_cells)) +
                           "; marked ratio " + std::to_string(round.ratio) + ", " +
                           std::to_string(round.thickness) + " cells too thin"};
}

/** Marks the pending leaves (flags[n] == kPending) and fills in the round's
 * totals over all leaves. */
Status Evaluate(const field::RefinementField& field, const geometry::Bvh& bvh,
                const field::FieldOptions& o, const FractionFn& progress, const Grid& g,
                std::vector<uint8_t>* flags, RefineRound* round) {
  Grid pending;  // the same box, only the pending leaves (no copy of the others)
  pending.origin = g.origin;
  pending.coarse_size = g.coarse_size;
  pending.dims = g.dims;
  std::vector<uint32_t> where;
  for (std::size_t n = 0; n < g.cells.size(); ++n)
    if ((*flags)[n] == kPending) {
      pending.cells.push_back(g.cells[n]);
      where.push_back(static_cast<uint32_t>(n));
      (*flags)[n] = 0;
    }
  // Evaluate at every level (so a cap is reported truthfully); refine below max_level.
  field::FieldOptions every = o;
  every.max_level = 1 << 20;
  field::MarkResult m = field::MarkCells(field, pending, bvh, every, progress);
  if (m.status != Status::kOk) return m.status;
  for (std::size_t k = 0; k < m.cells.size(); ++k) (*flags)[where[m.cells[k]]] = m.why[k];
  round->cells = g.cells.size();
  for (uint8_t f : *flags) {
    round->marked += f != 0;
    round->curvature += (f & field::kMarkedByCurvature) != 0;
    round->thickness += (f & field::kMarkedByThickness) != 0;
    round->sizing += (f & field::kMarkedBySizing) != 0;
  }
  round->ratio = g.cells.empty() ? 0 : static_cast<double>(round->marked) / g.cells.size();
  return Status::kOk;
}

/** One round of step 2 (the last one, `last`, only evaluates). Returns false
 * when the loop ends. */
bool RefineRoundOnce(const field::RefinementField& field, const geometry::Bvh& bvh,
                     const field::FieldOptions& o, const FractionFn& progress, bool last,
                     std::vector<uint8_t>* flags, AdaptiveGridResult* r) {
  RefineRound round;
  Status st = Evaluate(field, bvh, o, progress, r->grid, flags, &round);
  if (st != Status::kOk) {
    r->status = st;
    r->message = "cancelled while refining the grid";
    return false;
  }
  r->rounds.push_back(round);
  if (round.ratio < o.alpha && (!o.strict_thickness || round.thickness == 0)) return false;
  if (last) {
    r->warnings.push_back({"max_rounds", "adaptive refinement stopped after " +
                                             std::to_string(kMaxRounds) + " rounds: marked ratio " +
                                             std::to_string(round.ratio) + ", " +
                                             std::to_string(round.thickness) + " cells too thin"});
    return false;
  }
  std::vector<uint32_t> refinable;
  for (std::size_t n = 0; n < flags->size(); ++n)
    if ((*flags)[n] && r->grid.cells[n].level < o.max_level)
      refinable.push_back(static_cast<uint32_t>(n));
  if (refinable.empty()) {
    r->warnings.push_back({"max_level", "refinement criteria not met at --max-level " +
                                            std::to_string(o.max_level) + ": marked ratio " +
                                            std::to_string(round.ratio) + ", " +
                                            std::to_string(round.thickness) +
                                            " cells too thin for " +
                                            std::to_string(o.min_layers) + " layers"});
    return false;
  }
  double would = RefinedCellCount(r->grid.cells.size(), refinable.size());
  if (would > o.max_cells) {
    r->warnings.push_back(BudgetWarning(round, would, o.max_cells));
    return false;
  }
  Grid next = r->grid;
  std::vector<uint8_t> next_flags = *flags;
  const std::size_t balance = RefineBalanced(&next, refinable, &next_flags);
  if (static_cast<double>(next.cells.size()) > o.max_cells) {
    r->warnings.push_back(BudgetWarning(round, static_cast<double>(next.cells.size()), o.max_cells));
    return false;
  }
  r->rounds.back().balance = balance;
  r->grid = std::move(next);
  *flags = std::move(next_flags);
  return true;
}

/** o with max_level lowered so that no level passes kMaxAxisCells along an
 * axis (with a warning when it had to be). */
field::FieldOptions CapLevel(const Grid& coarse, const field::FieldOptions& o,
                             std::vector<Warning>* warnings) {
  field::FieldOptions capped = o;
  int64_t extent = std::max({coarse.dims[0], coarse.dims[1], coarse.dims[2], 1});
  for (int l = 0; l < o.max_level; ++l, extent *= 3)
    if (extent * 3 > kMaxAxisCells) {
      capped.max_level = l;
      warnings->push_back({"max_level", "adaptive grid: --max-level lowered to " +
                                            std::to_string(l) + " (over " +
                                            std::to_string(kMaxAxisCells) +
                                            " cells along an axis)"});
      break;
    }
  return capped;
}

}  // namespace

Grid RefineCells(const Grid& g, const std::vector<uint32_t>& cells) {
  Grid out = g;
  Refine(&out, cells, nullptr, nullptr, nullptr);
  return out;
}

std::size_t RefineAndBalance(Grid* g, const std::vector<uint32_t>& cells) {
  return RefineBalanced(g, cells, nullptr);
}

std::size_t BalanceGrid(Grid* g) {
  std::vector<uint32_t> work(g->cells.size());
  for (std::size_t n = 0; n < work.size(); ++n) work[n] = static_cast<uint32_t>(n);
  return BalanceFrom(g, std::move(work), nullptr);
}

bool IsBalanced(const Grid& g, std::string* why) {
  LeafMap map(g);
  for (std::size_t n = 0; n < g.cells.size(); ++n) {
    std::vector<uint32_t> bad = Unbalanced(g, map, {static_cast<uint32_t>(n)}, nullptr);
    if (bad.empty()) continue;
    if (why)
      *why = "leaf " + std::to_string(n) + " (level " + std::to_string(g.cells[n].level) +
             ") touches leaf " + std::to_string(bad[0]) + " (level " +
             std::to_string(g.cells[bad[0]].level) + ")";
    return false;
  }
  return true;
}

AdaptiveGridResult RefineToField(const Grid& coarse, const field::RefinementField& field,
                                 const geometry::Bvh& bvh, const field::FieldOptions& o,
                                 const FractionFn& progress) {
  AdaptiveGridResult r;
  if (o.max_level < 0 || o.max_level > field::kMaxLevel || !(o.max_cells >= 1)) {
    r.status = Status::kInvalidOption;
    r.message = "adaptive grid: max-level must be in [0, " + std::to_string(field::kMaxLevel) +
                "] and max-cells >= 1";
    return r;
  }
  const field::FieldOptions capped = CapLevel(coarse, o, &r.warnings);
  r.grid = coarse;
  // The up-front step takes the sizing and curvature targets only. Per-sample thickness
  // targets over-refine: a ray from next to a sharp edge measures the wedge, not the wall,
  // and asks for the finest level along every such edge; the rounds test the thickness
  // rule itself (with its crease exemption) instead.
  field::RefinementField upfront = field;
  upfront.min_layers = 0;
  if (!RefineUpFront(upfront, capped, progress, &r))
    r.warnings.push_back({"max_cells", "the levels the field asks for need more than "
                                       "--max-cells cells; refined as far as it fits"});
  if (r.status != Status::kOk) return r;
  std::vector<uint8_t> flags(r.grid.cells.size(), kPending);
  for (int round = 0; round <= kMaxRounds; ++round) {
    FractionFn step;
    if (progress)
      step = [&progress, round](double f) { return progress(1.0 - 1.0 / (round + 2 + f)); };
    if (!RefineRoundOnce(field, bvh, capped, step, round == kMaxRounds, &flags, &r)) break;
  }
  for (const GridCell& c : r.grid.cells) r.finest_level = std::max<int>(r.finest_level, c.level);
  return r;
}

}  // namespace hex::grid
