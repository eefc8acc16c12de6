// Bounding volume hierarchy: binned surface-area-heuristic build (Wald, "On
// fast Construction of SAH-based Bounding Volume Hierarchies", 2007), exact
// single-triangle kernels from bvh_internal.h, and the hierarchical generalised
// winding number of Barill et al., "Fast Winding Numbers for Soups and Clouds"
// (SIGGRAPH 2018), with the far field to second order (dipole + moment).
//
// Determinism: every split depends only on the *set* of triangles in a node
// (bounds, bin counts, a total order for median splits), partitions use our own
// loop, and leaves are sorted by id, so the tree is identical on every platform
// built with -ffp-contract=off.
#include "core/geometry/bvh.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <new>
#include <utility>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include "core/geometry/bvh_internal.h"

#if defined(__linux__) && !defined(__EMSCRIPTEN__)
#include <sys/mman.h>
#endif

namespace hex::geometry {
namespace {

using internal::Cross;
using internal::Dot;
using internal::Norm;
using internal::Norm2;
using internal::Sub;

constexpr uint32_t kLeafSize = 4;
/// Entries of Bvh::tri_ per leaf-order triangle: 3 vertex ids, then the
/// original triangle id.
constexpr uint32_t kTriStride = 4;
constexpr std::size_t kCacheLine = 64;
#if defined(__linux__) && !defined(__EMSCRIPTEN__)
/// Arrays of at least this size get transparent huge pages (Linux only).
constexpr std::size_t kHugePage = std::size_t(2) << 20;
#endif
constexpr int kBins = 16;
/// Nodes of at most kSmallNode triangles are binned with kSmallBins bins.
constexpr uint32_t kSmallNode = 16;
constexpr int kSmallBins = 8;
constexpr uint32_t kMaxSahDepth = 64;  ///< deeper nodes split at the median
constexpr int kStackSize = 128;  ///< > kMaxSahDepth + log2(2^32 / kLeafSize)
/// Far-field acceptance: a node is far when |p - c| > beta * radius.
constexpr double kWindingBeta = 2.0;
constexpr double kMinBeta = 1.5;
/// Inside(): fast values this close to 0.5 are recomputed with kInsideBeta (the
/// fast error stays far below this margin: max ~0.06 measured).
constexpr double kInsideRecheck = 0.25;
constexpr double kInsideBeta = 16.0;
constexpr double kPi = 3.14159265358979323846;
/// Relative widening of ray/box slab intervals, so rounding never culls a box
/// whose triangle the (watertight) triangle test would hit.
constexpr double kSlabPad = 1e-10;
constexpr float kFloatMax = std::numeric_limits<float>::max();
constexpr float kFloatInf = std::numeric_limits<float>::infinity();

inline Vec3 VertexAt(const double* pos, uint32_t v) {
  const double* q = pos + 3 * std::size_t(v);
  return {q[0], q[1], q[2]};
}

using internal::BvhNode;
using internal::BvhWinding;

/** Cache-line aligned storage; on Linux, blocks of at least kHugePage bytes are
 * huge-page aligned and advised as such (fewer page faults and TLB misses).
 */
void* AllocateBig(std::size_t bytes) {
#if defined(__linux__) && !defined(__EMSCRIPTEN__)
  if (bytes >= kHugePage) {
    const std::size_t rounded = (bytes + kHugePage - 1) / kHugePage * kHugePage;
    void* p = ::operator new(rounded, std::align_val_t(kHugePage));
    madvise(p, rounded, MADV_HUGEPAGE);  // a hint; failure is harmless
    return p;
  }
#endif
  return ::operator new(bytes, std::align_val_t(kCacheLine));
}

/** Releases a block of AllocateBig(bytes). */
void FreeBig(void* p, std::size_t bytes) {
#if defined(__linux__) && !defined(__EMSCRIPTEN__)
  if (bytes >= kHugePage) {
    ::operator delete(p, std::align_val_t(kHugePage));
    return;
  }
#else
  (void)bytes;
#endif
  ::operator delete(p, std::align_val_t(kCacheLine));
}

/** std::allocator replacement for the large build-time arrays. */
template <class T>
struct BigAllocator {
  using value_type = T;
  BigAllocator() = default;
  template <class U>
  BigAllocator(const BigAllocator<U>&) {}
  T* allocate(std::size_t n) {
    return static_cast<T*>(AllocateBig(n * sizeof(T)));
  }
  void deallocate(T* p, std::size_t n) { FreeBig(p, n * sizeof(T)); }
  /// resize() default-initialises (no zero fill of scratch that is written
  /// before it is read).
  template <class U, class... Args>
  void construct(U* p, Args&&... args) {
    if constexpr (sizeof...(Args) == 0) {
      ::new (static_cast<void*>(p)) U;
    } else {
      ::new (static_cast<void*>(p)) U(std::forward<Args>(args)...);
    }
  }
  bool operator==(const BigAllocator&) const { return true; }
  bool operator!=(const BigAllocator&) const { return false; }
};
template <class T>
using BigVector = std::vector<T, BigAllocator<T>>;

/** Four floats, one SSE/WASM-SIMD register where the target has one (GCC/Clang
 * vector extension, lowered to scalar code elsewhere; same results either way).
 * Build boxes keep x, y, z in lanes 0-2 and 0 in lane 3. */
typedef float F4 __attribute__((vector_size(16)));

inline F4 Min4(F4 a, F4 b) { return b < a ? b : a; }
inline F4 Max4(F4 a, F4 b) { return a < b ? b : a; }

/** Build boxes are clamped to +-kBuildClamp so that centroid sums and extents
 * stay finite; node boxes reaching the clamp are widened to infinity. */
constexpr float kBuildClamp = kFloatMax / 4;
constexpr F4 kEmptyLo = {kFloatMax, kFloatMax, kFloatMax, kFloatMax};
constexpr F4 kEmptyHi = {-kFloatMax, -kFloatMax, -kFloatMax, -kFloatMax};

/** Largest float below the finite-or-+inf float f: std::nextafter without a
 * libm call per rounded coordinate. */
inline float StepDown(float f) {
  if (f == 0) return -std::numeric_limits<float>::denorm_min();
  uint32_t u;
  std::memcpy(&u, &f, sizeof u);
  u = f > 0 ? u - 1 : u + 1;
  std::memcpy(&f, &u, sizeof f);
  return f;
}

/** Largest float <= x (float boxes must contain the double triangles). */
inline float RoundDown(double x) {
  const float f = static_cast<float>(x);
  return static_cast<double>(f) > x ? StepDown(f) : f;
}

/** Smallest float >= x. */
inline float RoundUp(double x) { return -RoundDown(-x); }

/** Half the surface area of a float box (lanes 0-2). */
inline double HalfArea(F4 lo, F4 hi) {
  const double dx = double(hi[0]) - lo[0], dy = double(hi[1]) - lo[1];
  const double dz = double(hi[2]) - lo[2];
  return dx * dy + dy * dz + dz * dx;
}

/** Vertex indices in range and finite corners. */
bool TriangleValid(const Surface& s, std::size_t t) {
  const std::size_t nv = s.VertexCount();
  for (int k = 0; k < 3; ++k) {
    const uint32_t v = s.triangles[3 * t + k];
    if (v >= nv) return false;
    for (int a = 0; a < 3; ++a) {
      if (!std::isfinite(s.positions[3 * v + a])) return false;
    }
  }
  return true;
}

/** Outward-rounded float bounds of one triangle (32 bytes, lane 3 = 0). Its
 * centroid, doubled, is lo + hi. */
struct BuildPrim {
  F4 lo, hi;
};

/** Everything the top-down build moves around, partitioned in place (no
 * second buffer: on the machines we measured, first-touch page faults of
 * fresh memory cost as much as the partition itself). After the build, id
 * lists the original triangle ids in leaf order (each leaf sorted by id). */
struct BuildData {
  BigVector<BuildPrim> prim;
  BigVector<uint32_t> id;
};

/** Build box of triangle t; grows the exact `bounds`. */
BuildPrim TriangleBox(const Surface& s, std::size_t t, Box3& bounds) {
  Box3 b;
  for (int k = 0; k < 3; ++k) {
    const double* p = &s.positions[3 * std::size_t(s.triangles[3 * t + k])];
    for (int a = 0; a < 3; ++a) {
      b.min[a] = std::min(b.min[a], p[a]);
      b.max[a] = std::max(b.max[a], p[a]);
    }
  }
  BuildPrim prim;
  prim.lo = prim.hi = F4{0, 0, 0, 0};
  for (int a = 0; a < 3; ++a) {
    prim.lo[a] = std::clamp(RoundDown(b.min[a]), -kBuildClamp, kBuildClamp);
    prim.hi[a] = std::clamp(RoundUp(b.max[a]), -kBuildClamp, kBuildClamp);
    bounds.min[a] = std::min(bounds.min[a], b.min[a]);
    bounds.max[a] = std::max(bounds.max[a], b.max[a]);
  }
  return prim;
}

/** Build records of the usable triangles; grows `bounds` by their exact
 * corners. */
void GatherTriangles(const Surface& s, BuildData& d, Box3& bounds) {
  const std::size_t nt = s.TriangleCount();
  d.prim.resize(nt);
  d.id.resize(nt);
  std::size_t n = 0;
  for (std::size_t t = 0; t < nt; ++t) {
    if (!TriangleValid(s, t)) continue;
    d.prim[n] = TriangleBox(s, t, bounds);
    d.id[n++] = static_cast<uint32_t>(t);
  }
  d.prim.resize(n);
  d.id.resize(n);
}

/** Box and (doubled) centroid box of a range of build records. */
struct RangeBounds {
  F4 lo = kEmptyLo, hi = kEmptyHi, clo = kEmptyLo, chi = kEmptyHi;
};

RangeBounds BoundsOf(const BuildPrim* p, uint32_t n) {
  RangeBounds r;
  for (uint32_t i = 0; i < n; ++i) {
    r.lo = Min4(r.lo, p[i].lo);
    r.hi = Max4(r.hi, p[i].hi);
    const F4 c = p[i].lo + p[i].hi;
    r.clo = Min4(r.clo, c);
    r.chi = Max4(r.chi, c);
  }
  return r;
}

/** Axis of widest centroid spread (lowest axis on ties). */
int WidestAxis(const RangeBounds& r) {
  const F4 e = r.chi - r.clo;
  int axis = 0;
  for (int a = 1; a < 3; ++a) {
    if (e[a] > e[axis]) axis = a;
  }
  return axis;
}

/** Uniform bins over the centroid range of one axis. The same BinOf decides
 * binning and partitioning, so both always agree. */
struct BinGrid {
  int axis = 0;
  int count = 0;  ///< number of bins; 0 when the centroids coincide
  float cmin = 0;
  float scale = 0;
};

inline int BinOf(const BuildPrim& p, const BinGrid& g) {
  const float c = p.lo[g.axis] + p.hi[g.axis];
  const int k = static_cast<int>((c - g.cmin) * g.scale);  // c >= cmin
  return k < g.count - 1 ? k : g.count - 1;
}

/** Fewer bins for small nodes: the per-node sweep, not the per-triangle work,
 * dominates there. */
int BinCount(uint32_t n) { return n <= kSmallNode ? kSmallBins : kBins; }

BinGrid MakeBinGrid(const RangeBounds& r, uint32_t n) {
  BinGrid g;
  g.axis = WidestAxis(r);
  const float extent = r.chi[g.axis] - r.clo[g.axis];
  const int bins = BinCount(n);
  const float scale = float(bins) / extent;
  if (!(extent > 0) || !(scale > 0) || !(scale < kFloatInf)) return g;
  g.count = bins;
  g.cmin = r.clo[g.axis];
  g.scale = scale;
  return g;
}

struct Bins {
  F4 lo[kBins], hi[kBins];
  uint32_t count[kBins];
  void Clear(int n) {
    for (int k = 0; k < n; ++k)
      lo[k] = kEmptyLo, hi[k] = kEmptyHi, count[k] = 0;
  }
  void Add(int k, const BuildPrim& p) {
    lo[k] = Min4(lo[k], p.lo);
    hi[k] = Max4(hi[k], p.hi);
    ++count[k];
  }
};

/** Bins a range. Even and odd records go to separate bin sets (merged at the
 * end) so that runs of records in one bin do not form one long dependency
 * chain; min/max and counts do not depend on the order. */
void BinRange(const BuildPrim* p, uint32_t n, const BinGrid& g, Bins& out) {
  Bins other;
  out.Clear(g.count);
  other.Clear(g.count);
  uint32_t i = 0;
  for (; i + 1 < n; i += 2) {
    out.Add(BinOf(p[i], g), p[i]);
    other.Add(BinOf(p[i + 1], g), p[i + 1]);
  }
  if (i < n) out.Add(BinOf(p[i], g), p[i]);
  for (int k = 0; k < g.count; ++k) {
    out.lo[k] = Min4(out.lo[k], other.lo[k]);
    out.hi[k] = Max4(out.hi[k], other.hi[k]);
    out.count[k] += other.count[k];
  }
}

/** Cheapest SAH plane between bins: records with bin < result go left; -1 when
 * no plane leaves both sides non-empty. */
int SweepBins(const Bins& b, int count) {
  double right_cost[kBins];
  F4 lo = kEmptyLo, hi = kEmptyHi;
  uint32_t n = 0;
  for (int k = count - 1; k > 0; --k) {
    lo = Min4(lo, b.lo[k]);
    hi = Max4(hi, b.hi[k]);
    n += b.count[k];
    right_cost[k] = n ? HalfArea(lo, hi) * n : -1.0;
  }
  lo = kEmptyLo, hi = kEmptyHi;
  n = 0;
  int best = -1;
  double best_cost = std::numeric_limits<double>::infinity();
  for (int s = 1; s < count; ++s) {
    lo = Min4(lo, b.lo[s - 1]);
    hi = Max4(hi, b.hi[s - 1]);
    n += b.count[s - 1];
    if (n == 0 || right_cost[s] < 0) continue;
    const double cost = HalfArea(lo, hi) * n + right_cost[s];
    if (cost < best_cost) best_cost = cost, best = s;
  }
  return best;
}

/** Branch-free in-place partition (Lomuto: every record is swapped with the
 * first right one; the left count advances when the record goes left);
 * returns the left count. The order inside each side does not matter: every
 * later decision depends only on the set of records in a range. */
uint32_t PartitionInPlace(BuildPrim* p, uint32_t* id, uint32_t n,
                          const BinGrid& g, int split_bin) {
  uint32_t j = 0;
  for (uint32_t i = 0; i < n; ++i) {
    const BuildPrim x = p[i];
    const uint32_t xid = id[i];
    const bool left = BinOf(x, g) < split_bin;
    p[i] = p[j];
    id[i] = id[j];
    p[j] = x;
    id[j] = xid;
    j += left;
  }
  return j;
}

/** Object-median split along `axis`, total order (centroid, id). */
uint32_t MedianInPlace(BuildPrim* p, uint32_t* id, uint32_t n, int axis) {
  std::vector<uint32_t> idx(n);
  for (uint32_t i = 0; i < n; ++i) idx[i] = i;
  const uint32_t mid = n / 2;
  auto key = [&](uint32_t i) { return p[i].lo[axis] + p[i].hi[axis]; };
  std::nth_element(idx.begin(), idx.begin() + mid, idx.end(),
                   [&](uint32_t x, uint32_t y) {
                     const float cx = key(x), cy = key(y);
                     return cx < cy || (cx == cy && id[x] < id[y]);
                   });
  const std::vector<BuildPrim> prims(p, p + n);
  const std::vector<uint32_t> ids(id, id + n);
  for (uint32_t j = 0; j < n; ++j) {
    p[j] = prims[idx[j]];
    id[j] = ids[idx[j]];
  }
  return mid;
}

/** Splits n records (binned SAH, median as the fallback) in place; returns
 * the left count, always in [1, n - 1]. */
uint32_t SplitRange(BuildPrim* p, uint32_t* id, uint32_t n,
                    const RangeBounds& r, uint32_t depth) {
  const BinGrid g = MakeBinGrid(r, n);
  if (depth < kMaxSahDepth && g.count > 0) {
    Bins bins;
    BinRange(p, n, g, bins);
    const int split = SweepBins(bins, g.count);
    if (split > 0) return PartitionInPlace(p, id, n, g, split);
  }
  return MedianInPlace(p, id, n, WidestAxis(r));
}

/** Stores a build box as a node box; sides at the clamp become infinite (a
 * lo clamped down from beyond +kBuildClamp, or a hi clamped up, only widens
 * the box). */
void SetNodeBox(const RangeBounds& r, BvhNode& node) {
  for (int k = 0; k < 3; ++k) {
    node.lo[k] = r.lo[k] <= -kBuildClamp ? -kFloatInf : r.lo[k];
    node.hi[k] = r.hi[k] >= kBuildClamp ? kFloatInf : r.hi[k];
  }
}

/** Sorts a leaf's ids ascending (insertion sort; at most kLeafSize). */
void SortLeaf(uint32_t* ids, uint32_t n) {
  for (uint32_t i = 1; i < n; ++i) {
    const uint32_t v = ids[i];
    uint32_t j = i;
    for (; j > 0 && ids[j - 1] > v; --j) ids[j] = ids[j - 1];
    ids[j] = v;
  }
}

struct BuildTask {
  uint32_t begin, end, depth, node;
};

/** Top-down build with an explicit stack. Node 0 is the root, node 1 unused,
 * and each split appends its two children side by side (depth-first order).
 * Leaves d.id in leaf order. */
template <class NodeVec>
void BuildTree(BuildData& d, NodeVec& nodes) {
  nodes.clear();
  const uint32_t n = static_cast<uint32_t>(d.id.size());
  if (n == 0) return;
  // A leaf holds >= 1 triangle, so 2 * n slots always suffice; untouched
  // capacity costs address space only (no reallocation copies).
  nodes.reserve(2 * std::size_t(n) + 2);
  nodes.emplace_back();
  std::vector<BuildTask> stack = {{0, n, 0, 0}};
  while (!stack.empty()) {
    const BuildTask t = stack.back();
    stack.pop_back();
    const uint32_t count = t.end - t.begin;
    BuildPrim* p = &d.prim[t.begin];
    uint32_t* id = &d.id[t.begin];
    const RangeBounds r = BoundsOf(p, count);
    SetNodeBox(r, nodes[t.node]);
    if (count <= kLeafSize) {
      SortLeaf(id, count);
      nodes[t.node].first = t.begin;
      nodes[t.node].count = count;
      continue;
    }
    if (nodes.size() == 1) nodes.emplace_back();  // sibling pairs at even slots
    const uint32_t child = static_cast<uint32_t>(nodes.size());
    nodes.resize(nodes.size() + 2);
    nodes[t.node].first = child;
    const uint32_t mid = t.begin + SplitRange(p, id, count, r, t.depth);
    stack.push_back({mid, t.end, t.depth + 1, child + 1});
    stack.push_back({t.begin, mid, t.depth + 1, child});
  }
}
/** Area and radius of a node's triangles, kept beside BvhWinding while building
 * it. */
struct Extent {
  double area = 0;
  double radius = 0;
};

inline Vec3 FloatVec(const float* f) { return {f[0], f[1], f[2]}; }

/** Stores a double vector as float (the far-field data is kept in single
 * precision). */
inline void StoreFloat(const Vec3& v, float* out) {
  for (int k = 0; k < 3; ++k) out[k] = static_cast<float>(v[k]);
}

/** Winding data of a leaf from its triangles: dipole, centre, radius, 2nd
 * moment. */
Extent LeafWinding(const double* pos, const uint32_t* tri, uint32_t count,
                   const BvhNode& node, BvhWinding& w) {
  Extent e;
  Vec3 weighted{}, dipole{}, center{};
  Vec3 normal[kLeafSize], centroid[kLeafSize];
  for (uint32_t i = 0; i < count; ++i) {
    const uint32_t* t = &tri[kTriStride * i];
    const Vec3 a = VertexAt(pos, t[0]), b = VertexAt(pos, t[1]);
    const Vec3 c = VertexAt(pos, t[2]);
    normal[i] = internal::Scale(Cross(Sub(b, a), Sub(c, a)), 0.5);
    centroid[i] =
        internal::Scale(internal::Add(a, internal::Add(b, c)), 1.0 / 3.0);
    const double area = Norm(normal[i]);
    dipole = internal::Add(dipole, normal[i]);
    e.area += area;
    weighted = internal::Add(weighted, internal::Scale(centroid[i], area));
  }
  for (int k = 0; k < 3; ++k) {
    center[k] = e.area > 0 ? weighted[k] / e.area
                           : 0.5 * (double(node.lo[k]) + node.hi[k]);
  }
  StoreFloat(center, w.center);
  StoreFloat(dipole, w.dipole);
  const Vec3 cf = FloatVec(w.center);
  double moment[9] = {0, 0, 0, 0, 0, 0, 0, 0, 0};
  for (uint32_t i = 0; i < count; ++i) {
    const Vec3 r = Sub(centroid[i], cf);
    for (int j = 0; j < 9; ++j) moment[j] += normal[i][j / 3] * r[j % 3];
  }
  for (int j = 0; j < 9; ++j) w.moment[j] = static_cast<float>(moment[j]);
  // sqrt is monotone and correctly rounded: one root of the largest square
  // equals the largest root.
  double r2 = 0;
  for (uint32_t i = 0; i < count; ++i) {
    for (int k = 0; k < 3; ++k) {
      const Vec3 v = VertexAt(pos, tri[kTriStride * i + k]);
      r2 = std::max(r2, Norm2(Sub(v, cf)));
    }
  }
  e.radius = std::sqrt(r2);
  return e;
}

/** Distance from c to the farthest corner of the box: a bound on the node
 * radius. */
double BoxCornerRadius(const Vec3& c, const BvhNode& node) {
  double r2 = 0;
  for (int k = 0; k < 3; ++k) {
    const double d =
        std::max(std::fabs(c[k] - node.lo[k]), std::fabs(node.hi[k] - c[k]));
    r2 += d * d;
  }
  return std::sqrt(r2);
}

/** Adds a child's second moment, shifted to the parent centre: M + D (c_child -
 * c)^T. */
void AddShiftedMoment(const BvhWinding& child, const Vec3& center,
                      double* moment) {
  const Vec3 shift = Sub(FloatVec(child.center), center);
  for (int j = 0; j < 9; ++j) {
    moment[j] +=
        double(child.moment[j]) + double(child.dipole[j / 3]) * shift[j % 3];
  }
}

/** Winding data of an inner node from its children's. */
Extent MergeWinding(const BvhWinding& l, const BvhWinding& r, const Extent& el,
                    const Extent& er, const BvhNode& node, BvhWinding& w) {
  Extent e;
  e.area = el.area + er.area;
  const Vec3 cl = FloatVec(l.center), cr = FloatVec(r.center);
  Vec3 center, dipole;
  for (int k = 0; k < 3; ++k) {
    dipole[k] = double(l.dipole[k]) + r.dipole[k];
    center[k] = e.area > 0 ? (el.area * cl[k] + er.area * cr[k]) / e.area
                           : 0.5 * (double(node.lo[k]) + node.hi[k]);
  }
  StoreFloat(center, w.center);
  StoreFloat(dipole, w.dipole);
  const Vec3 cf = FloatVec(w.center);
  double moment[9] = {0, 0, 0, 0, 0, 0, 0, 0, 0};
  AddShiftedMoment(l, cf, moment);
  AddShiftedMoment(r, cf, moment);
  for (int j = 0; j < 9; ++j) w.moment[j] = static_cast<float>(moment[j]);
  const double via_children =
      std::max(Norm(Sub(cl, cf)) + el.radius, Norm(Sub(cr, cf)) + er.radius);
  e.radius = std::min(via_children, BoxCornerRadius(cf, node));
  return e;
}

/** Far-field solid angle of a node seen from p, d = center - p, d2 = |d|^2:
 * dipole term D.d/|d|^3 plus the second-order term tr(M)/|d|^3 - 3 d^T M
 * d/|d|^5. */
inline double FarSolidAngle(const BvhWinding& w, const Vec3& d, double d2) {
  const float* m = w.moment;
  const double md0 = m[0] * d[0] + m[1] * d[1] + m[2] * d[2];
  const double md1 = m[3] * d[0] + m[4] * d[1] + m[5] * d[2];
  const double md2 = m[6] * d[0] + m[7] * d[1] + m[8] * d[2];
  const double dmd = d[0] * md0 + d[1] * md1 + d[2] * md2;
  const double trace = double(m[0]) + m[4] + m[8];
  const double dipole =
      w.dipole[0] * d[0] + w.dipole[1] * d[1] + w.dipole[2] * d[2];
  const double inv_d3 = 1.0 / (d2 * std::sqrt(d2));
  return (dipole + trace - 3.0 * dmd / d2) * inv_d3;
}

/** Far-field data of every node, bottom-up (children have larger indices). */
template <class NodeVec, class WindingVec>
void BuildWinding(const NodeVec& nodes, const double* pos, const uint32_t* tri,
                  WindingVec& winding) {
  winding.assign(nodes.size(), BvhWinding());
  BigVector<Extent> extent(nodes.size());
  for (std::size_t i = nodes.size(); i-- > 0;) {
    if (i == 1) continue;  // the unused slot
    const BvhNode& n = nodes[i];
    extent[i] = n.count ? LeafWinding(pos, &tri[kTriStride * n.first], n.count,
                                      n, winding[i])
                        : MergeWinding(winding[n.first], winding[n.first + 1],
                                       extent[n.first], extent[n.first + 1], n,
                                       winding[i]);
    const double far = kWindingBeta * extent[i].radius;
    winding[i].far2 = RoundUp(far * far);
  }
}

/** Squared distance from p to a node box (0 inside). */
inline double BoxDistance2(const BvhNode& n, const Vec3& p) {
  double d2 = 0;
  for (int k = 0; k < 3; ++k) {
    const double d = std::max(std::max(n.lo[k] - p[k], p[k] - n.hi[k]), 0.0);
    d2 += d * d;
  }
  return d2;
}

/** Slab test of a ray against a node box within [t0, t1]; sets the entry t. */
inline bool RayBox(const BvhNode& n, const Vec3& o, const Vec3& inv, double t0,
                   double t1, double& t_enter) {
  for (int k = 0; k < 3; ++k) {
    double tn = (n.lo[k] - o[k]) * inv[k];
    double tf = (n.hi[k] - o[k]) * inv[k];
    if (tn > tf) std::swap(tn, tf);
    tn -= std::fabs(tn) * kSlabPad;
    tf += std::fabs(tf) * kSlabPad;
    // Written so that a NaN (ray in the slab's plane) leaves the interval
    // unchanged.
    t0 = tn > t0 ? tn : t0;
    t1 = tf < t1 ? tf : t1;
  }
  t_enter = t0;
  return t0 <= t1;
}

/** Closed box-box overlap. */
inline bool BoxesOverlap(const BvhNode& n, const Box3& b) {
  for (int k = 0; k < 3; ++k) {
    if (n.lo[k] > b.max[k] || n.hi[k] < b.min[k]) return false;
  }
  return true;
}

/** True for a box with min <= max on every axis (and no NaN). */
bool BoxValid(const Box3& b) {
  for (int k = 0; k < 3; ++k) {
    if (!(b.min[k] <= b.max[k])) return false;
  }
  return true;
}

Vec3 InverseDirection(const Vec3& dir) {
  return {1.0 / dir[0], 1.0 / dir[1], 1.0 / dir[2]};
}

/** Starts loading the cache line at p (no effect on results). */
inline void Prefetch(const void* p) {
#if defined(__GNUC__) || defined(__clang__)
  __builtin_prefetch(p);
#else
  (void)p;
#endif
}

/** Starts loading what a visit of `node` reads first (its children's pair, or
 * its leaf records), so that misses overlap. No effect on results. */
inline void PrefetchBelow(const BvhNode& node, const BvhNode* nodes,
                          const uint32_t* tri) {
  if (node.count) {
    Prefetch(tri + kTriStride * node.first);
  } else {
    Prefetch(nodes + node.first);
  }
}

/** Traversal stack entry with the key (distance or ray t) it was pushed with.
 */
struct Entry {
  uint32_t node;
  double key;
};

/** Leaf-order triangle records {v0, v1, v2, id} with the vertices renumbered
 * in first-use order, and the used positions in that order: a leaf's triangles
 * and corners sit side by side in memory (same values, fewer cache misses). */
template <class TriVec, class PosVec>
void LeafOrderRecords(const Surface& s, const BigVector<uint32_t>& order,
                      TriVec& tri, PosVec& pos) {
  constexpr uint32_t kUnset = 0xffffffffu;
  BigVector<uint32_t> remap(s.VertexCount(), kUnset);
  tri.resize(kTriStride * order.size());
  pos.resize(std::min(s.positions.size(), 9 * order.size()));
  uint32_t used = 0;
  for (std::size_t i = 0; i < order.size(); ++i) {
    const uint32_t id = order[i];
    for (int k = 0; k < 3; ++k) {
      const uint32_t v = s.triangles[3 * std::size_t(id) + k];
      if (remap[v] == kUnset) {
        remap[v] = used;
        std::copy_n(&s.positions[3 * std::size_t(v)], 3,
                    &pos[3 * std::size_t(used)]);
        ++used;
      }
      tri[kTriStride * i + k] = remap[v];
    }
    tri[kTriStride * i + 3] = id;
  }
  pos.resize(3 * std::size_t(used));
}

using internal::BvhWideNode;

/** Collapses the binary tree into 4-wide nodes: a wide node holds its binary
 * node's grandchildren (a leaf child stands for itself), in depth-first
 * order. Leaves wide empty when the leaf encoding cannot hold the tree (2^29
 * leaf-order entries or more) or its box reaches beyond +-1e30. */
template <class NodeVec, class WideVec>
void BuildWide(const NodeVec& nodes, std::size_t entries, WideVec& wide) {
  wide.clear();
  if (nodes.empty() || entries > BvhWideNode::kFirstMask) return;
  for (int k = 0; k < 3; ++k) {
    if (!(nodes[0].lo[k] >= -1e30f && nodes[0].hi[k] <= 1e30f)) return;
  }
  // Wide nodes: the root, then one per inner grandchild, at most half the
  // binary nodes plus one. Reserving touches no memory; each node is written
  // once as it is appended (fresh pages cost more than the collapse itself).
  wide.reserve(nodes.size() / 2 + 1);
  wide.emplace_back();
  struct Task {
    uint32_t node, wide;
  };
  std::vector<Task> stack = {{0, 0}};
  while (!stack.empty()) {
    const Task t = stack.back();
    stack.pop_back();
    uint32_t child[4];
    int count = 0;
    const BvhNode& b = nodes[t.node];
    if (b.count) {
      child[count++] = t.node;  // a root leaf
    } else {
      for (uint32_t c = b.first; c < b.first + 2; ++c) {
        if (nodes[c].count) {
          child[count++] = c;
        } else {
          child[count++] = nodes[c].first;
          child[count++] = nodes[c].first + 1;
        }
      }
    }
    uint32_t slot_wide[4] = {};
    for (int j = 0; j < count; ++j) {
      if (nodes[child[j]].count) continue;
      slot_wide[j] = static_cast<uint32_t>(wide.size());
      wide.emplace_back();
    }
    BvhWideNode& w = wide[t.wide];
    for (int j = 0; j < count; ++j) {
      const BvhNode& c = nodes[child[j]];
      for (int k = 0; k < 3; ++k) {
        w.lo[k][j] = c.lo[k];
        w.hi[k][j] = c.hi[k];
      }
      w.child[j] = c.count
                       ? BvhWideNode::kLeaf |
                             (c.count - 1) << BvhWideNode::kCountShift | c.first
                       : slot_wide[j];
    }
    for (int j = count - 1; j >= 0; --j) {
      if (!nodes[child[j]].count) stack.push_back({child[j], slot_wide[j]});
    }
  }
}

}  // namespace

Bvh::Bvh(const Surface& surface) : triangle_count_(surface.TriangleCount()) {
  BuildData data;
  GatherTriangles(surface, data, bounds_);
  BuildTree(data, nodes_);
  BuildWide(nodes_, data.id.size(), wide_);
  parent_.assign(nodes_.size(), 0);
  for (std::size_t i = 0; i < nodes_.size(); ++i) {
    if (i == 1 || nodes_[i].count) continue;
    parent_[nodes_[i].first] = parent_[nodes_[i].first + 1] =
        static_cast<uint32_t>(i);
  }
  data.prim = BigVector<BuildPrim>();
  LeafOrderRecords(surface, data.id, tri_, positions_);
  data.id = BigVector<uint32_t>();
  BuildWinding(nodes_, positions_.data(), tri_.data(), winding_);
}

void* Bvh::AllocateArray(std::size_t bytes) { return AllocateBig(bytes); }

void Bvh::FreeArray(void* p, std::size_t bytes) { FreeBig(p, bytes); }

Box3 Bvh::Bounds() const { return bounds_; }

bool Bvh::ClosestInEntries(uint32_t first, uint32_t count, const Vec3& p,
                           ClosestState& st) const {
  const double* pos = positions_.data();
  bool changed = false;
  for (uint32_t i = first; i < first + count; ++i) {
    const uint32_t* t = &tri_[kTriStride * i];
    const internal::TrianglePoint tp = internal::ClosestPointOnTriangle(
        p, VertexAt(pos, t[0]), VertexAt(pos, t[1]), VertexAt(pos, t[2]));
    const double d2 = Norm2(Sub(p, tp.point));
    const int32_t id = static_cast<int32_t>(t[3]);
    if (d2 < st.best_d2 ||
        (d2 == st.best_d2 && (st.best.triangle < 0 || id < st.best.triangle))) {
      st.best_d2 = d2;
      st.best = {id, tp.point, tp.bary, d2};
      changed = true;
    }
  }
  return changed;
}

void Bvh::ClosestInLeaf(uint32_t leaf, const Vec3& p, ClosestState& st) const {
  const BvhNode& node = nodes_[leaf];
  if (ClosestInEntries(node.first, node.count, p, st)) st.leaf = leaf;
}

void Bvh::ClosestInSubtree(uint32_t root, const Vec3& p,
                           ClosestState& st) const {
  Entry stack[kStackSize];
  int sp = 0;
  uint32_t n = root;
  for (;;) {
    const BvhNode& node = nodes_[n];
    if (node.count) {
      ClosestInLeaf(n, p, st);
    } else {
      uint32_t near = node.first, far = node.first + 1;
      double dn = BoxDistance2(nodes_[near], p),
             df = BoxDistance2(nodes_[far], p);
      if (df < dn) {
        std::swap(near, far);
        std::swap(dn, df);
      }
      if (df <= st.best_d2) {
        PrefetchBelow(nodes_[far], nodes_.data(), tri_.data());
        stack[sp++] = {far, df};
      }
      if (dn <= st.best_d2) {
        n = near;
        continue;
      }
    }
    do {
      if (sp == 0) return;
      --sp;
    } while (stack[sp].key > st.best_d2);
    n = stack[sp].node;
  }
}

namespace {

/** Float bound on the wide tree's computed squared box distances: a child
 * whose computed value exceeds it is farther than sqrt(best_d2) from p. The
 * float distance differs from the exact one to the same box by the rounding
 * of p (u |p|, u = 2^-24 per coordinate) and of at most 7 float operations;
 * the slack `pad` >= 4u max|p| and the factor 1 + 1e-6 cover both, and the
 * result is rounded up. */
inline float WideBound2(double best_d2, double pad) {
  if (!(best_d2 < std::numeric_limits<double>::infinity())) return kFloatInf;
  const double r = (std::sqrt(best_d2) + pad) * (1 + 1e-6);
  const double b = r * r + 1e-30;
  return b < kFloatMax ? RoundUp(b) : kFloatInf;
}

/** Computed squared distances from pf to the four child boxes of w. */
inline F4 WideDistances(const BvhWideNode& w, const float* pf) {
  F4 d2 = {0, 0, 0, 0};
  const F4 zero = {0, 0, 0, 0};
  for (int k = 0; k < 3; ++k) {
    const F4 pk = {pf[k], pf[k], pf[k], pf[k]};
    F4 lo, hi;
    std::memcpy(&lo, w.lo[k], sizeof lo);
    std::memcpy(&hi, w.hi[k], sizeof hi);
    const F4 d = Max4(Max4(lo - pk, pk - hi), zero);
    d2 = d2 + d * d;
  }
  return d2;
}

/** Index of the lowest set bit (mask != 0). */
inline int Lowest(int mask) {
#if defined(__GNUC__) || defined(__clang__)
  return __builtin_ctz(static_cast<unsigned>(mask));
#else
  int j = 0;
  while (!(mask & (1 << j))) ++j;
  return j;
#endif
}

/** Slots of w holding a child whose computed squared distance is at most
 * bound (bit j for slot j); sets near to the nearest of them (the lowest slot
 * on ties) when there is one. */
inline int NearestWithin(const BvhWideNode& w, F4 d2, float bound, int& near) {
#if defined(__SSE2__)
  const __m128 dv = reinterpret_cast<__m128>(d2);
  const __m128i empty =
      _mm_cmpeq_epi32(_mm_load_si128(reinterpret_cast<const __m128i*>(w.child)),
                      _mm_set1_epi32(-1));
  const __m128 ok = _mm_andnot_ps(_mm_castsi128_ps(empty),
                                  _mm_cmple_ps(dv, _mm_set1_ps(bound)));
  const int mask = _mm_movemask_ps(ok);
  if (!mask) return 0;
  const __m128 dm =
      _mm_or_ps(_mm_and_ps(ok, dv), _mm_andnot_ps(ok, _mm_set1_ps(kFloatInf)));
  __m128 m = _mm_min_ps(dm, _mm_shuffle_ps(dm, dm, _MM_SHUFFLE(2, 3, 0, 1)));
  m = _mm_min_ps(m, _mm_shuffle_ps(m, m, _MM_SHUFFLE(1, 0, 3, 2)));
  near = Lowest(_mm_movemask_ps(_mm_cmpeq_ps(dm, m)) & mask);
  return mask;
#else
  int mask = 0;
  for (int j = 0; j < 4; ++j) {
    if (w.child[j] == BvhWideNode::kEmpty || !(d2[j] <= bound)) continue;
    if (!mask || d2[j] < d2[near]) near = j;
    mask |= 1 << j;
  }
  return mask;
#endif
}

/** Wide traversal stack entry. */
struct WideEntry {
  uint32_t child;
  float key;
};

}  // namespace

void Bvh::ClosestWide(const Vec3& p, ClosestState& st) const {
  const float pf[3] = {static_cast<float>(p[0]), static_cast<float>(p[1]),
                       static_cast<float>(p[2])};
  const double pad =
      2.4e-7 * std::max({std::fabs(p[0]), std::fabs(p[1]), std::fabs(p[2])});
  float bound = WideBound2(st.best_d2, pad);
  const BvhWideNode* wide = wide_.data();
  const uint32_t* tri = tri_.data();
  // Each visit pushes at most 3 entries and writes 4 (branch-free); depth <=
  // the binary depth.
  WideEntry stack[3 * kStackSize + 4];
  int sp = 0;
  uint32_t c = 0;  // the root
  for (;;) {
    if (c & BvhWideNode::kLeaf) {
      const uint32_t first = c & BvhWideNode::kFirstMask;
      const uint32_t count = ((c >> BvhWideNode::kCountShift) & 3) + 1;
      if (ClosestInEntries(first, count, p, st))
        bound = WideBound2(st.best_d2, pad);
    } else {
      const BvhWideNode& w = wide[c];
      const F4 d2 = WideDistances(w, pf);
      int near = 0;
      const int mask = NearestWithin(w, d2, bound, near);
      if (mask) {
        // The nearest child next; the others pushed (all four slots written,
        // only the wanted ones kept: no branch per child).
        const int rest = mask & ~(1 << near);
        float key[4];
        std::memcpy(key, &d2, sizeof key);
        for (int j = 0; j < 4; ++j) {
          stack[sp] = {w.child[j], key[j]};
          sp += (rest >> j) & 1;
        }
        if (rest) {
          const uint32_t far = stack[sp - 1].child;
          Prefetch(far & BvhWideNode::kLeaf
                       ? static_cast<const void*>(
                             tri + kTriStride * (far & BvhWideNode::kFirstMask))
                       : static_cast<const void*>(wide + far));
        }
        c = w.child[near];
        continue;
      }
    }
    do {
      if (sp == 0) return;
      --sp;
    } while (stack[sp].key > bound);
    c = stack[sp].child;
  }
}

ClosestHit Bvh::Closest(const Vec3& p, double max_distance2) const {
  ClosestState st;
  st.best_d2 = max_distance2;
  if (nodes_.empty() || !(BoxDistance2(nodes_[0], p) <= max_distance2))
    return st.best;
  bool wide = !wide_.empty();
  for (int k = 0; k < 3; ++k) wide = wide && std::fabs(p[k]) < 1e30;
  if (wide) {
    ClosestWide(p, st);
  } else {
    ClosestInSubtree(0, p, st);
  }
  return st.best;
}

namespace {

/// ClosestMany prefetches the input point and output slot this many queries
/// ahead.
constexpr uint32_t kClosestAhead = 8;
/// ClosestMany orders at most this many points at a time (bounds its scratch
/// memory at 16 bytes per point of a chunk).
constexpr std::size_t kClosestChunk = std::size_t(1) << 20;

/** Spreads the low 10 bits of v to every third bit. */
inline uint32_t Spread10(uint32_t v) {
  v &= 0x3ffu;
  v = (v | (v << 16)) & 0x030000ffu;
  v = (v | (v << 8)) & 0x0300f00fu;
  v = (v | (v << 4)) & 0x030c30c3u;
  v = (v | (v << 2)) & 0x09249249u;
  return v;
}

/** 30-bit Morton code of p on a 1024^3 lattice over `box` (clamped; NaN
 * coordinates map to 0). */
inline uint32_t MortonCode(const Vec3& p, const Box3& box) {
  uint32_t code = 0;
  for (int k = 0; k < 3; ++k) {
    const double ext = box.max[k] - box.min[k];
    const double u = ext > 0 ? (p[k] - box.min[k]) / ext : 0.0;
    const double c = u >= 0 ? (u < 1 ? u * 1024.0 : 1023.0) : 0.0;
    code |= Spread10(static_cast<uint32_t>(c)) << k;
  }
  return code;
}

/** Indices [begin, begin + count) ordered by Morton code of their points
 * (stable: equal codes keep index order). LSD radix sort, 3 passes of 10 bits.
 */
void MortonOrder(const Vec3* points, std::size_t begin, uint32_t count,
                 const Box3& box, std::vector<uint32_t>& order,
                 std::vector<uint32_t>& keys, std::vector<uint32_t>& scratch,
                 std::vector<uint32_t>& scratch_keys) {
  order.resize(count);
  keys.resize(count);
  scratch.resize(count);
  scratch_keys.resize(count);
  for (uint32_t i = 0; i < count; ++i) {
    order[i] = i;
    keys[i] = MortonCode(points[begin + i], box);
  }
  for (int shift = 0; shift < 30; shift += 10) {
    uint32_t start[1025] = {};
    for (uint32_t i = 0; i < count; ++i)
      ++start[((keys[i] >> shift) & 1023) + 1];
    for (int b = 0; b < 1024; ++b) start[b + 1] += start[b];
    for (uint32_t i = 0; i < count; ++i) {
      const uint32_t slot = start[(keys[i] >> shift) & 1023]++;
      scratch[slot] = order[i];
      scratch_keys[slot] = keys[i];
    }
    order.swap(scratch);
    keys.swap(scratch_keys);
  }
}

}  // namespace

void Bvh::ClosestMany(const Vec3* points, std::size_t n, ClosestHit* out,
                      double max_distance2) const {
  std::vector<uint32_t> order, keys, scratch, scratch_keys;
  for (std::size_t begin = 0; begin < n; begin += kClosestChunk) {
    const uint32_t count =
        static_cast<uint32_t>(std::min(kClosestChunk, n - begin));
    MortonOrder(points, begin, count, bounds_, order, keys, scratch,
                scratch_keys);
    for (uint32_t i = 0; i < count; ++i) {
      if (i + kClosestAhead < count) {  // the point and slot used soon
        const std::size_t ahead = begin + order[i + kClosestAhead];
        Prefetch(&points[ahead]);
        Prefetch(&out[ahead]);
      }
      const std::size_t q = begin + order[i];
      out[q] = Closest(points[q], max_distance2);
    }
  }
}

namespace {

/** Squared reach of a search with bound best_d2 from a point that moved
 * `moved` since the anchor was set, padded so that rounding can only make
 * the skip test below more cautious. */
inline double Reach2(double best_d2, double moved) {
  const double r = std::sqrt(best_d2) + moved;
  return r * r * (1 + 1e-9) + 1e-300;
}

/** Anchor leaf box diagonals beyond which a point is searched from the root
 * (a far anchor only loosens the first bound). */
constexpr double kAnchorReach = 2.0;
/// The anchor is this many levels above the answer's leaf: re-anchoring,
/// which walks the whole path, is then needed only when the answer leaves
/// that subtree (consecutive answers often alternate between nearby leaves).
constexpr int kAnchorHeight = 4;

/// Moves (in anchor diagonals) after which the path distances are measured
/// again from the current point.
constexpr double kRefreshReach = 1.0;

/** Squared diagonal of a node box. */
double BoxDiagonal2(const BvhNode& n) {
  double d2 = 0;
  for (int k = 0; k < 3; ++k) {
    const double e = double(n.hi[k]) - n.lo[k];
    d2 += e * e;
  }
  return d2;
}

/** The ancestor `kAnchorHeight` levels above a leaf (or the root). */
uint32_t AnchorOf(uint32_t leaf, const uint32_t* parent) {
  for (int h = 0; h < kAnchorHeight && leaf != 0; ++h) leaf = parent[leaf];
  return leaf;
}

}  // namespace

void ClosestQuery::Anchor(uint32_t leaf, const Vec3& p, bool refresh) {
  const uint32_t anchor = AnchorOf(leaf, bvh_->parent_.data());
  if (anchor == anchor_ && !refresh) return;
  if (refresh || anchor_ == kNoLeaf) {
    ref_ = p;
    levels_ = 0;
    SetAnchor(anchor, 0);
    const double diag2 = BoxDiagonal2(bvh_->nodes_[anchor]);
    far2_ = kAnchorReach * kAnchorReach * diag2;
    refresh2_ = kRefreshReach * kRefreshReach * diag2;
    return;
  }
  // Keep the part of the old path above the lowest common ancestor (its
  // distances, from ref_, stay valid). Parents precede children in nodes_, so
  // both paths descend in index and a merge finds that ancestor.
  const uint32_t* parent = bvh_->parent_.data();
  int j = 0, fresh = 0;
  bool shared = false;
  for (uint32_t x = anchor; x != 0; x = parent[x], ++fresh) {
    while (j < levels_ && path_[j] > x) ++j;
    shared = j < levels_ && path_[j] == x;
    if (shared) break;
  }
  if (!shared || fresh == 0) {  // nothing shared below the root, or the new
    SetAnchor(anchor, 0);       // anchor is an old path node: re-measure
    return;
  }
  std::memmove(&path_[fresh], &path_[j], (levels_ - j) * sizeof(path_[0]));
  std::memmove(&clear2_[fresh], &clear2_[j],
               (levels_ - j) * sizeof(clear2_[0]));
  levels_ = fresh + (levels_ - j);
  SetAnchor(anchor, fresh);
}

void ClosestQuery::SetAnchor(uint32_t anchor, int count) {
  // Fills levels [0, count) (all of them when count is 0) from `anchor` up.
  const auto& nodes = bvh_->nodes_;
  anchor_ = anchor;
  int k = 0;
  for (uint32_t n = anchor; n != 0 && (count == 0 || k < count);
       n = bvh_->parent_[n], ++k) {
    path_[k] = n;
    clear2_[k] = BoxDistance2(nodes[n ^ 1u], ref_);  // pairs at even slots
  }
  if (count == 0) levels_ = k;
}

ClosestHit ClosestQuery::FromRoot(const Vec3& p, double max_distance2) {
  Bvh::ClosestState st;
  st.best_d2 = max_distance2;
  st.leaf = kNoLeaf;
  if (BoxDistance2(bvh_->nodes_[0], p) <= max_distance2)
    bvh_->ClosestInSubtree(0, p, st);
  // Anchoring walks the whole path; it pays only if the next point is near,
  // so it waits for that point (scattered queries then cost no more than
  // Bvh::Closest). The leaf box scaled by the anchor's width in leaves on a
  // surface, 2^(height / 2), estimates the anchor's reach.
  anchor_ = kNoLeaf;
  pending_ = st.leaf;
  pending_ref_ = p;
  if (st.leaf != kNoLeaf) {
    const double reach = kAnchorReach * double(1 << (kAnchorHeight / 2));
    pending_far2_ = reach * reach * BoxDiagonal2(bvh_->nodes_[st.leaf]);
  }
  return st.best;
}

ClosestHit ClosestQuery::Closest(const Vec3& p, double max_distance2) {
  if (bvh_->nodes_.empty()) return ClosestHit();
  if (anchor_ == kNoLeaf && pending_ != kNoLeaf &&
      Norm2(Sub(p, pending_ref_)) <= pending_far2_) {
    Anchor(pending_, pending_ref_, true);
  }
  pending_ = kNoLeaf;
  const double moved2 = Norm2(Sub(p, ref_));
  if (anchor_ == kNoLeaf || !(moved2 <= far2_))
    return FromRoot(p, max_distance2);
  Bvh::ClosestState st;
  st.best_d2 = max_distance2;
  st.leaf = kNoLeaf;
  if (bvh_->nodes_[anchor_].count) {
    bvh_->ClosestInLeaf(anchor_, p, st);
  } else {
    bvh_->ClosestInSubtree(anchor_, p, st);
  }
  const double moved = std::sqrt(moved2);
  double bound = st.best_d2, reach2 = Reach2(bound, moved);
  // The anchor subtree and the siblings on its path partition the triangles.
  for (int k = 0; k < levels_; ++k) {
    // Beyond the bound by the triangle inequality: skipped unseen.
    if (clear2_[k] > reach2) continue;
    const uint32_t s = path_[k] ^ 1u;
    if (!(BoxDistance2(bvh_->nodes_[s], p) <= st.best_d2)) continue;
    bvh_->ClosestInSubtree(s, p, st);
    if (st.best_d2 != bound) bound = st.best_d2, reach2 = Reach2(bound, moved);
  }
  if (st.leaf != kNoLeaf) Anchor(st.leaf, p, !(moved2 <= refresh2_));
  return st.best;
}

RayHit Bvh::FirstHit(const Vec3& origin, const Vec3& dir, double t_min,
                     double t_max) const {
  RayHit best;
  const internal::RayShear shear = internal::MakeRayShear(origin, dir);
  if (nodes_.empty() || !shear.valid || !(t_min < t_max)) return best;
  const Vec3 inv = InverseDirection(dir);
  const double t_lo =
      std::nextafter(t_min, std::numeric_limits<double>::infinity());
  double t_hi = t_max;
  Entry stack[kStackSize];
  int sp = 0;
  double t_enter = 0;
  if (RayBox(nodes_[0], origin, inv, t_lo, t_hi, t_enter))
    stack[sp++] = {0, t_enter};
  while (sp > 0) {
    const Entry e = stack[--sp];
    if (e.key > t_hi) continue;
    const BvhNode& node = nodes_[e.node];
    if (node.count) {
      for (uint32_t i = node.first; i < node.first + node.count; ++i) {
        const uint32_t* t = &tri_[kTriStride * i];
        RayHit h;
        if (!internal::RayTriangle(shear, VertexAt(positions_.data(), t[0]),
                                   VertexAt(positions_.data(), t[1]),
                                   VertexAt(positions_.data(), t[2]), t_lo,
                                   t_hi, h.t, h.bary)) {
          continue;
        }
        h.triangle = static_cast<int32_t>(tri_[kTriStride * i + 3]);
        if (h.t == t_hi && best.triangle >= 0 && h.triangle > best.triangle)
          continue;
        t_hi = h.t;
        best = h;
      }
      continue;
    }
    Entry l{node.first, 0}, r{node.first + 1, 0};
    const bool hl = RayBox(nodes_[l.node], origin, inv, t_lo, t_hi, l.key);
    const bool hr = RayBox(nodes_[r.node], origin, inv, t_lo, t_hi, r.key);
    if (hl && hr && r.key < l.key) std::swap(l, r);
    if (hl && hr) {
      stack[sp++] = r;
      stack[sp++] = l;
    } else if (hl || hr) {
      stack[sp++] = hl ? l : r;
    }
  }
  return best;
}

std::array<RayHit, 2> Bvh::FirstHitBothWays(const Vec3& origin,
                                            const Vec3& dir) const {
  std::array<RayHit, 2> hits;
  hits[0] = FirstHit(origin, dir);
  hits[1] = FirstHit(origin, {-dir[0], -dir[1], -dir[2]});
  if (hits[1].triangle >= 0) hits[1].t = -hits[1].t;
  return hits;
}

std::vector<RayHit> Bvh::SegmentHits(const Vec3& a, const Vec3& b) const {
  std::vector<RayHit> hits;
  const Vec3 dir = Sub(b, a);
  const internal::RayShear shear = internal::MakeRayShear(a, dir);
  if (nodes_.empty() || !shear.valid) return hits;
  const Vec3 inv = InverseDirection(dir);
  const double* pos = positions_.data();
  uint32_t stack[kStackSize];
  int sp = 0;
  stack[sp++] = 0;
  while (sp > 0) {
    const BvhNode& node = nodes_[stack[--sp]];
    double t_enter;
    if (!RayBox(node, a, inv, 0.0, 1.0, t_enter)) continue;
    if (!node.count) {
      stack[sp++] = node.first + 1;
      stack[sp++] = node.first;
      continue;
    }
    for (uint32_t i = node.first; i < node.first + node.count; ++i) {
      const uint32_t* t = &tri_[kTriStride * i];
      RayHit h;
      if (internal::RayTriangle(shear, VertexAt(pos, t[0]), VertexAt(pos, t[1]),
                                VertexAt(pos, t[2]), 0.0, 1.0, h.t, h.bary)) {
        h.triangle = static_cast<int32_t>(tri_[kTriStride * i + 3]);
        hits.push_back(h);
      }
    }
  }
  std::sort(hits.begin(), hits.end(), [](const RayHit& x, const RayHit& y) {
    return x.t < y.t || (x.t == y.t && x.triangle < y.triangle);
  });
  return hits;
}

bool Bvh::TriangleHitsBox(uint32_t entry, const Box3& box) const {
  const uint32_t* t = &tri_[kTriStride * entry];
  const double* pos = positions_.data();
  return internal::TriangleOverlapsBox(VertexAt(pos, t[0]), VertexAt(pos, t[1]),
                                       VertexAt(pos, t[2]), box.min, box.max);
}

template <class Stop>
bool Bvh::VisitBoxTriangles(const Box3& box, Stop&& stop) const {
  if (nodes_.empty() || !BoxValid(box)) return false;
  uint32_t stack[kStackSize];
  int sp = 0;
  stack[sp++] = 0;
  while (sp > 0) {
    const BvhNode& node = nodes_[stack[--sp]];
    if (!BoxesOverlap(node, box)) continue;
    if (!node.count) {
      stack[sp++] = node.first + 1;
      stack[sp++] = node.first;
      continue;
    }
    for (uint32_t i = node.first; i < node.first + node.count; ++i) {
      if (TriangleHitsBox(i, box) && stop(i)) return true;
    }
  }
  return false;
}

std::vector<uint32_t> Bvh::BoxTriangles(const Box3& box) const {
  std::vector<uint32_t> out;
  VisitBoxTriangles(box, [&](uint32_t i) {
    out.push_back(tri_[kTriStride * i + 3]);
    return false;
  });
  std::sort(out.begin(), out.end());
  return out;
}

bool Bvh::BoxOverlapsAny(const Box3& box) const {
  return VisitBoxTriangles(box, [](uint32_t) { return true; });
}

double Bvh::ExactLeafWinding(const BvhNode& node, const Vec3& p) const {
  const double* pos = positions_.data();
  double sum = 0;
  for (uint32_t i = node.first; i < node.first + node.count; ++i) {
    const uint32_t* t = &tri_[kTriStride * i];
    sum += internal::SolidAngle(p, VertexAt(pos, t[0]), VertexAt(pos, t[1]),
                                VertexAt(pos, t[2]));
  }
  return sum;
}

double Bvh::Winding(const Vec3& p, double far_scale2) const {
  if (nodes_.empty()) return 0.0;
  double sum = 0;  // solid angle, steradians
  uint32_t stack[kStackSize];
  int sp = 0;
  stack[sp++] = 0;
  while (sp > 0) {
    const uint32_t n = stack[--sp];
    const BvhWinding& w = winding_[n];
    const Vec3 d{w.center[0] - p[0], w.center[1] - p[1], w.center[2] - p[2]};
    const double d2 = Norm2(d);
    if (d2 > w.far2 * far_scale2) {
      sum += FarSolidAngle(w, d, d2);
      continue;
    }
    const BvhNode& node = nodes_[n];
    if (node.count) {
      sum += ExactLeafWinding(node, p);
    } else {
      stack[sp++] = node.first + 1;
      stack[sp++] = node.first;
    }
  }
  return sum / (4.0 * kPi);
}

double Bvh::WindingNumber(const Vec3& p) const { return Winding(p, 1.0); }

double Bvh::WindingNumberWithBeta(const Vec3& p, double beta) const {
  const double ratio = std::max(beta, kMinBeta) / kWindingBeta;
  return Winding(p, ratio * ratio);
}

bool Bvh::Inside(const Vec3& p) const {
  const double w = WindingNumber(p);
  if (std::fabs(w - 0.5) >= kInsideRecheck) return w >= 0.5;
  return WindingNumberWithBeta(p, kInsideBeta) >= 0.5;
}

}  // namespace hex::geometry
