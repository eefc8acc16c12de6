#include "core/field/leaf_index.h"

#include <algorithm>
#include <cmath>

namespace hex::field::internal {
namespace {

/** splitmix64 finaliser: spreads packed keys over the table. */
uint64_t Mix(uint64_t x) {
  x ^= x >> 30;
  x *= 0xbf58476d1ce4e5b9ull;
  x ^= x >> 27;
  x *= 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}

}  // namespace

int64_t LeafIndex::Pow3(int level) {
  int64_t p = 1;
  for (int l = 0; l < level; ++l) p *= 3;
  return p;
}

LeafIndex LeafIndex::Uniform(const grid::Grid& coarse, int level) {
  LeafIndex x;
  x.mode_ = Mode::kImplicit;
  x.origin_ = coarse.origin;
  x.coarse_size_ = coarse.coarse_size;
  for (int a = 0; a < 3; ++a) x.dims_[a] = coarse.dims[a];
  x.uniform_level_ = level;
  x.count_ = static_cast<std::size_t>(x.Extent(level, 0) * x.Extent(level, 1) *
                                      x.Extent(level, 2));
  x.level_mask_ = 1u << level;
  x.min_level_ = x.max_level_ = level;
  return x;
}

LeafIndex LeafIndex::Of(const grid::Grid& g) {
  LeafIndex x;
  x.grid_ = &g;
  x.origin_ = g.origin;
  x.coarse_size_ = g.coarse_size;
  for (int a = 0; a < 3; ++a) x.dims_[a] = g.dims[a];
  x.count_ = g.cells.size();
  x.min_level_ = 31;
  for (const grid::GridCell& c : g.cells) {
    x.level_mask_ |= 1u << c.level;
    x.min_level_ = std::min<int>(x.min_level_, c.level);
    x.max_level_ = std::max<int>(x.max_level_, c.level);
  }
  if (g.cells.empty()) x.min_level_ = 0;
  const int l = x.max_level_;
  const int64_t nx = x.Extent(l, 0), ny = x.Extent(l, 1), nz = x.Extent(l, 2);
  // In double: at deep levels the product of the extents passes int64.
  if (x.min_level_ == l && !g.cells.empty() &&
      static_cast<double>(g.cells.size()) == double(nx) * double(ny) * double(nz)) {
    x.uniform_level_ = l;
    bool identity = true;
    x.lattice_.assign(g.cells.size(), 0xffffffffu);
    for (std::size_t n = 0; n < g.cells.size(); ++n) {
      const auto& ijk = g.cells[n].ijk;
      int64_t lin = ijk[0] + nx * (ijk[1] + ny * static_cast<int64_t>(ijk[2]));
      identity = identity && lin == static_cast<int64_t>(n);
      if (lin >= 0 && lin < nx * ny * nz)
        x.lattice_[lin] = static_cast<uint32_t>(n);
    }
    x.mode_ = identity ? Mode::kIdentity : Mode::kLattice;
    if (identity) x.lattice_.clear();
    return x;
  }
  x.mode_ = Mode::kHash;
  x.BuildHash();
  return x;
}

uint64_t LeafIndex::Key(int level, int64_t i, int64_t j, int64_t k) {
  return (static_cast<uint64_t>(level) << 60) |
         (static_cast<uint64_t>(i + 1) << 40) |
         (static_cast<uint64_t>(j + 1) << 20) | static_cast<uint64_t>(k + 1);
}

void LeafIndex::BuildHash() {
  std::size_t cap = 16;
  while (cap < 2 * count_ + 16) cap *= 2;
  keys_.assign(cap, 0);
  values_.assign(cap, 0);
  for (std::size_t n = 0; n < count_; ++n) {
    const grid::GridCell& c = grid_->cells[n];
    uint64_t key = Key(c.level, c.ijk[0], c.ijk[1], c.ijk[2]);
    std::size_t slot = Mix(key) & (cap - 1);
    while (keys_[slot] != 0 && keys_[slot] != key)
      slot = (slot + 1) & (cap - 1);
    keys_[slot] = key;
    values_[slot] = static_cast<uint32_t>(n);
  }
}

grid::GridCell LeafIndex::Cell(std::size_t index) const {
  if (mode_ != Mode::kImplicit) return grid_->cells[index];
  const int64_t nx = Extent(uniform_level_, 0), ny = Extent(uniform_level_, 1);
  grid::GridCell c;
  int64_t n = static_cast<int64_t>(index);
  c.ijk = {static_cast<int32_t>(n % nx), static_cast<int32_t>((n / nx) % ny),
           static_cast<int32_t>(n / (nx * ny))};
  c.level = static_cast<uint8_t>(uniform_level_);
  return c;
}

int64_t LeafIndex::Find(int level, int64_t i, int64_t j, int64_t k) const {
  if (!HasLevel(level)) return -1;
  const int64_t nx = Extent(level, 0), ny = Extent(level, 1),
                nz = Extent(level, 2);
  if (i < 0 || j < 0 || k < 0 || i >= nx || j >= ny || k >= nz) return -1;
  if (mode_ == Mode::kImplicit || mode_ == Mode::kIdentity)
    return i + nx * (j + ny * k);
  if (mode_ == Mode::kLattice) {
    uint32_t v = lattice_[i + nx * (j + ny * k)];
    return v == 0xffffffffu ? -1 : static_cast<int64_t>(v);
  }
  const uint64_t key = Key(level, i, j, k);
  const std::size_t mask = keys_.size() - 1;
  for (std::size_t slot = Mix(key) & mask; keys_[slot] != 0;
       slot = (slot + 1) & mask)
    if (keys_[slot] == key) return values_[slot];
  return -1;
}

int64_t LeafIndex::FindAtLevel(int level, const Vec3& p) const {
  if (!HasLevel(level)) return -1;
  double h = CellSize(level);
  std::array<int64_t, 3> ijk;
  for (int a = 0; a < 3; ++a) {
    double u = std::floor((p[a] - origin_[a]) / h);
    if (!(u >= 0 && u < static_cast<double>(Extent(level, a)))) return -1;
    ijk[a] = static_cast<int64_t>(u);
  }
  return Find(level, ijk[0], ijk[1], ijk[2]);
}

int64_t LeafIndex::FindContaining(const Vec3& p) const {
  for (int level = max_level_; level >= min_level_; --level) {
    int64_t n = FindAtLevel(level, p);
    if (n >= 0) return n;
  }
  return -1;
}

Box3 LeafIndex::CellBox(const grid::GridCell& c) const {
  return grid::CellBoxAt(origin_, coarse_size_, c);
}

Vec3 LeafIndex::Centre(const grid::GridCell& c) const {
  double h = CellSize(c.level);
  return {origin_[0] + (c.ijk[0] + 0.5) * h, origin_[1] + (c.ijk[1] + 0.5) * h,
          origin_[2] + (c.ijk[2] + 0.5) * h};
}

}  // namespace hex::field::internal
