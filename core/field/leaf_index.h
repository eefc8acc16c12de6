// Internal to core/field and core/grid: lookup of the leaves of a grid::Grid by
// (level, ijk), shared by the marking, the level choice, the VTK dump and the
// grid stage's adaptive refinement. Not a public interface of either stage.
// Mixed-level grids are hashed with 20 bits per axis: every level must have
// fewer than 2^20 - 1 cells along each axis (grid::RefineToField caps the level).
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "core/grid/grid.h"
#include "core/types.h"

namespace hex::field::internal {

using Vec3 = std::array<double, 3>;

/// Leaves of a grid, by (level, ijk). Three modes: an implicit uniform grid (no
/// cell list, cells in grid::UniformGrid order: i fastest, then j, then k), a
/// uniform cell list (lattice position -> cell index), or any mix of levels
/// (open-addressing hash). Cell geometry is computed here (origin + ijk *
/// coarse_size / 3^level), so the field library needs no code of the grid
/// library.
class LeafIndex {
 public:
  /// Implicit uniform grid: every level-0 cell of `coarse` subdivided `level`
  /// times.
  static LeafIndex Uniform(const grid::Grid& coarse, int level);
  /// The leaves of `g` (g must outlive the index).
  static LeafIndex Of(const grid::Grid& g);

  std::size_t Count() const { return count_; }
  grid::GridCell Cell(std::size_t index) const;
  /// Leaf index of cell (level, ijk), or -1 when that cell is not a leaf.
  int64_t Find(int level, int64_t i, int64_t j, int64_t k) const;
  /// Leaf containing p (floor per level, finest first), or -1.
  int64_t FindContaining(const Vec3& p) const;
  /// The leaf at `level` whose cell holds p by that level's floor, or -1.
  int64_t FindAtLevel(int level, const Vec3& p) const;

  const std::array<double, 3>& Origin() const { return origin_; }
  double CellSize(int level) const { return coarse_size_ / Pow3(level); }
  Box3 CellBox(const grid::GridCell& c) const;
  Vec3 Centre(const grid::GridCell& c) const;
  /// Cells per axis at `level`.
  int64_t Extent(int level, int axis) const {
    return dims_[axis] * Pow3(level);
  }
  bool HasLevel(int level) const {
    return level >= 0 && level < 32 && ((level_mask_ >> level) & 1);
  }
  int MinLevel() const { return min_level_; }
  int MaxLevel() const { return max_level_; }
  /// True when the leaves are one complete uniform grid (every cell of one
  /// level).
  bool IsCompleteUniform() const { return mode_ != Mode::kHash; }
  static int64_t Pow3(int level);
  /// Packed (level, ijk) of a cell, 20 bits per axis: the hash key of the
  /// mixed-level mode, also usable as a set key by callers.
  static uint64_t Key(int level, int64_t i, int64_t j, int64_t k);

 private:
  enum class Mode { kImplicit, kIdentity, kLattice, kHash };
  void BuildHash();
  Mode mode_ = Mode::kImplicit;
  const grid::Grid* grid_ = nullptr;
  std::array<double, 3> origin_{};
  double coarse_size_ = 1;
  std::array<int64_t, 3> dims_{};
  std::size_t count_ = 0;
  int uniform_level_ = 0;
  uint32_t level_mask_ = 0;
  int min_level_ = 0, max_level_ = 0;
  std::vector<uint32_t> lattice_;  ///< kLattice: linear position -> cell index
  std::vector<uint64_t> keys_;     ///< kHash: open addressing, 0 = empty
  std::vector<uint32_t> values_;
};

}  // namespace hex::field::internal
