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
  return {pos[3 * v], pos[3 * v + 1], pos[3 * v + 2]};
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
  bool operator==(const BigAllocator&) const { return true; }
  bool operator!=(const BigAllocator&) const { return false; }
};
template <class T>
using BigVector = std::vector<T, BigAllocator<T>>;

/** Float box used during the build; node boxes are unions of these. */
struct Aabb {
  float lo[3] = {kFloatMax, kFloatMax, kFloatMax};
  float hi[3] = {-kFloatMax, -kFloatMax, -kFloatMax};
  void Grow(const float* b_lo, const float* b_hi) {
    for (int k = 0; k < 3; ++k) {
      lo[k] = std::min(lo[k], b_lo[k]);
      hi[k] = std::max(hi[k], b_hi[k]);
    }
  }
  double HalfArea() const {
    const double dx = double(hi[0]) - lo[0], dy = double(hi[1]) - lo[1];
    const double dz = double(hi[2]) - lo[2];
    return dx * dy + dy * dz + dz * dx;
  }
};

/** Largest float <= x (float boxes must contain the double triangles). */
float RoundDown(double x) {
  float f = static_cast<float>(x);
  if (static_cast<double>(f) > x) f = std::nextafter(f, -kFloatInf);
  return f;
}

/** Smallest float >= x. */
float RoundUp(double x) {
  float f = static_cast<float>(x);
  if (static_cast<double>(f) < x) f = std::nextafter(f, kFloatInf);
  return f;
}

struct Bin {
  Aabb box;
  uint32_t count = 0;
};

struct SahSplit {
  int axis = -1;
  int bin = 0;  ///< triangles with bin index < this go left
};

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

/** One triangle during the build, moved along with the partitions so that every
 * pass reads memory sequentially. */
struct Prim {
  float box[6];  ///< outward-rounded bounds: lo xyz, hi xyz
  uint32_t id;
};
using Prims = BigVector<Prim>;

/** Build records of the usable triangles; grows `bounds` by their exact
 * corners. */
Prims GatherTriangles(const Surface& s, Box3& bounds) {
  const std::size_t nt = s.TriangleCount();
  Prims prims;
  prims.reserve(nt);
  for (std::size_t t = 0; t < nt; ++t) {
    if (!TriangleValid(s, t)) continue;
    Box3 b;
    for (int k = 0; k < 3; ++k) {
      const double* p = &s.positions[3 * s.triangles[3 * t + k]];
      for (int a = 0; a < 3; ++a) {
        b.min[a] = std::min(b.min[a], p[a]);
        b.max[a] = std::max(b.max[a], p[a]);
      }
    }
    Prim prim;
    prim.id = static_cast<uint32_t>(t);
    for (int a = 0; a < 3; ++a) {
      prim.box[a] = RoundDown(b.min[a]);
      prim.box[3 + a] = RoundUp(b.max[a]);
      bounds.min[a] = std::min(bounds.min[a], b.min[a]);
      bounds.max[a] = std::max(bounds.max[a], b.max[a]);
    }
    prims.push_back(prim);
  }
  return prims;
}

/** Centroid of a build box on axis a. */
inline float Centroid(const float* box, int a) {
  return 0.5f * (box[a] + box[a + 3]);
}

/** Bin of a centroid coordinate; identical formula for binning and
 * partitioning. */
inline int BinIndex(float c, float cmin, double scale) {
  const int k = static_cast<int>((double(c) - cmin) * scale);
  return std::max(0, std::min(kBins - 1, k));
}

/** Scale factors mapping centroid extents onto [0, kBins); 0 for a flat axis.
 */
void BinScales(const Aabb& cbox, double scale[3]) {
  for (int a = 0; a < 3; ++a) {
    const double extent = double(cbox.hi[a]) - cbox.lo[a];
    scale[a] = extent > 0 ? kBins / extent : 0.0;
  }
}

/** Best split plane of one axis' bins; updates best/best_cost when cheaper. */
void SweepAxis(const Bin* bins, int axis, SahSplit& best, double& best_cost) {
  double right_area[kBins];
  uint32_t right_count[kBins];
  Aabb acc;
  uint32_t n = 0;
  for (int k = kBins - 1; k > 0; --k) {
    acc.Grow(bins[k].box.lo, bins[k].box.hi);
    n += bins[k].count;
    right_area[k] = acc.HalfArea();
    right_count[k] = n;
  }
  Aabb left;
  uint32_t nl = 0;
  for (int s = 1; s < kBins; ++s) {
    left.Grow(bins[s - 1].box.lo, bins[s - 1].box.hi);
    nl += bins[s - 1].count;
    if (nl == 0 || right_count[s] == 0) continue;
    const double cost = left.HalfArea() * nl + right_area[s] * right_count[s];
    if (cost < best_cost) {
      best_cost = cost;
      best = {axis, s};
    }
  }
}

/** Binned SAH along the axis of widest centroid spread (Wald 2007 bins all
 * three; one axis costs a third and loses little). axis = -1 when the centroids
 * coincide. */
SahSplit FindSahSplit(const Prims& prims, uint32_t begin, uint32_t end,
                      const Aabb& cbox) {
  double scale[3];
  BinScales(cbox, scale);
  int axis = 0;
  for (int a = 1; a < 3; ++a) {
    if (cbox.hi[a] - cbox.lo[a] > cbox.hi[axis] - cbox.lo[axis]) axis = a;
  }
  SahSplit best;
  if (!(scale[axis] > 0)) return best;
  Bin bins[kBins];
  for (uint32_t i = begin; i < end; ++i) {
    const float* b = prims[i].box;
    Bin& bin = bins[BinIndex(Centroid(b, axis), cbox.lo[axis], scale[axis])];
    bin.box.Grow(b, b + 3);
    ++bin.count;
  }
  double best_cost = std::numeric_limits<double>::infinity();
  SweepAxis(bins, axis, best, best_cost);
  return best;
}

/** Bounds and centroid bounds of a range of prims. */
struct RangeBox {
  Aabb box, cbox;
  void Add(const float* b) {
    box.Grow(b, b + 3);
    const float c[3] = {Centroid(b, 0), Centroid(b, 1), Centroid(b, 2)};
    cbox.Grow(c, c);
  }
};

/** In-place partition of prims[begin, end) by the split; returns the first
 * right index and the bounds of both sides (saves a separate bounds pass per
 * node). */
uint32_t PartitionByBin(Prims& prims, uint32_t begin, uint32_t end,
                        const Aabb& cbox, const SahSplit& split, RangeBox& left,
                        RangeBox& right) {
  double scale[3];
  BinScales(cbox, scale);
  const int a = split.axis;
  uint32_t i = begin, j = end;
  while (i < j) {
    if (BinIndex(Centroid(prims[i].box, a), cbox.lo[a], scale[a]) < split.bin) {
      left.Add(prims[i].box);
      ++i;
    } else {
      std::swap(prims[i], prims[--j]);
      right.Add(prims[j].box);
    }
  }
  return i;
}

/** Bounds of prims[begin, end). */
RangeBox BoundsOf(const Prims& prims, uint32_t begin, uint32_t end) {
  RangeBox r;
  for (uint32_t i = begin; i < end; ++i) r.Add(prims[i].box);
  return r;
}

/** Object-median split along the widest centroid axis, total order (coordinate,
 * id). */
uint32_t MedianSplit(Prims& prims, uint32_t begin, uint32_t end,
                     const Aabb& cbox) {
  int axis = 0;
  for (int a = 1; a < 3; ++a) {
    if (cbox.hi[a] - cbox.lo[a] > cbox.hi[axis] - cbox.lo[axis]) axis = a;
  }
  const uint32_t mid = begin + (end - begin) / 2;
  std::nth_element(prims.begin() + begin, prims.begin() + mid,
                   prims.begin() + end, [axis](const Prim& x, const Prim& y) {
                     const float cx = Centroid(x.box, axis),
                                 cy = Centroid(y.box, axis);
                     return cx < cy || (cx == cy && x.id < y.id);
                   });
  return mid;
}

/** Split point of prims[begin, end) with both sides' bounds: binned SAH, median
 * as the fallback. */
uint32_t SplitRange(Prims& prims, uint32_t begin, uint32_t end, uint32_t depth,
                    const Aabb& cbox, RangeBox& left, RangeBox& right) {
  if (depth < kMaxSahDepth) {
    const SahSplit split = FindSahSplit(prims, begin, end, cbox);
    if (split.axis >= 0) {
      const uint32_t mid =
          PartitionByBin(prims, begin, end, cbox, split, left, right);
      if (mid > begin && mid < end) return mid;
    }
  }
  const uint32_t mid = MedianSplit(prims, begin, end, cbox);
  left = BoundsOf(prims, begin, mid);
  right = BoundsOf(prims, mid, end);
  return mid;
}

struct BuildTask {
  uint32_t begin, end, depth, node;
  RangeBox bounds;
};

/** Top-down build with an explicit stack. Node 0 is the root, node 1 unused,
 * and each split appends its two children side by side. Leaves list their
 * triangles by id. */
template <class NodeVec>
void BuildTree(Prims& prims, NodeVec& nodes) {
  nodes.clear();
  if (prims.empty()) return;
  // A leaf holds >= 1 triangle, so 2 * n slots always suffice; untouched
  // capacity costs address space only (no reallocation copies).
  nodes.reserve(2 * prims.size() + 2);
  nodes.emplace_back();
  const uint32_t n = static_cast<uint32_t>(prims.size());
  std::vector<BuildTask> stack = {{0, n, 0, 0, BoundsOf(prims, 0, n)}};
  while (!stack.empty()) {
    const BuildTask task = stack.back();
    stack.pop_back();
    std::copy(task.bounds.box.lo, task.bounds.box.lo + 3, nodes[task.node].lo);
    std::copy(task.bounds.box.hi, task.bounds.box.hi + 3, nodes[task.node].hi);
    if (task.end - task.begin <= kLeafSize) {
      nodes[task.node].first = task.begin;
      nodes[task.node].count = task.end - task.begin;
      std::sort(prims.begin() + task.begin, prims.begin() + task.end,
                [](const Prim& x, const Prim& y) { return x.id < y.id; });
      continue;
    }
    if (nodes.size() == 1)
      nodes.emplace_back();  // keeps sibling pairs at even indices
    const uint32_t child = static_cast<uint32_t>(nodes.size());
    nodes.resize(nodes.size() + 2);
    nodes[task.node].first = child;
    RangeBox left, right;
    const uint32_t mid = SplitRange(prims, task.begin, task.end, task.depth,
                                    task.bounds.cbox, left, right);
    stack.push_back({mid, task.end, task.depth + 1, child + 1, right});
    stack.push_back({task.begin, mid, task.depth + 1, child, left});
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
  for (uint32_t i = 0; i < count; ++i) {
    for (int k = 0; k < 3; ++k) {
      const Vec3 v = VertexAt(pos, tri[kTriStride * i + k]);
      e.radius = std::max(e.radius, Norm(Sub(v, cf)));
    }
  }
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

/** Starts loading what a visit of `node` reads first (its children's pair, or
 * its leaf records), so that misses overlap. No effect on results. */
inline void PrefetchBelow(const BvhNode& node, const BvhNode* nodes,
                          const uint32_t* tri) {
#if defined(__GNUC__) || defined(__clang__)
  if (node.count) {
    __builtin_prefetch(tri + kTriStride * node.first);
  } else {
    __builtin_prefetch(nodes + node.first);
  }
#else
  (void)node, (void)nodes, (void)tri;
#endif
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
void LeafOrderRecords(const Surface& s, const Prims& prims, TriVec& tri,
                      PosVec& pos) {
  constexpr uint32_t kUnset = 0xffffffffu;
  BigVector<uint32_t> remap(s.VertexCount(), kUnset);
  tri.resize(kTriStride * prims.size());
  pos.clear();
  pos.reserve(std::min(s.positions.size(), 9 * prims.size()));
  for (std::size_t i = 0; i < prims.size(); ++i) {
    const uint32_t id = prims[i].id;
    for (int k = 0; k < 3; ++k) {
      const uint32_t v = s.triangles[3 * std::size_t(id) + k];
      if (remap[v] == kUnset) {
        remap[v] = static_cast<uint32_t>(pos.size() / 3);
        pos.insert(pos.end(), &s.positions[3 * std::size_t(v)],
                   &s.positions[3 * std::size_t(v)] + 3);
      }
      tri[kTriStride * i + k] = remap[v];
    }
    tri[kTriStride * i + 3] = id;
  }
}

}  // namespace

Bvh::Bvh(const Surface& surface) : triangle_count_(surface.TriangleCount()) {
  Prims prims = GatherTriangles(surface, bounds_);
  BuildTree(prims, nodes_);
  LeafOrderRecords(surface, prims, tri_, positions_);
  prims = Prims();
  BuildWinding(nodes_, positions_.data(), tri_.data(), winding_);
}

void* Bvh::AllocateArray(std::size_t bytes) { return AllocateBig(bytes); }

void Bvh::FreeArray(void* p, std::size_t bytes) { FreeBig(p, bytes); }

Box3 Bvh::Bounds() const { return bounds_; }

ClosestHit Bvh::Closest(const Vec3& p, double max_distance2) const {
  ClosestHit best;
  if (nodes_.empty() || !(BoxDistance2(nodes_[0], p) <= max_distance2))
    return best;
  const double* pos = positions_.data();
  double best_d2 = max_distance2;
  Entry stack[kStackSize];
  int sp = 0;
  uint32_t n = 0;
  for (;;) {
    const BvhNode& node = nodes_[n];
    if (node.count) {
      for (uint32_t i = node.first; i < node.first + node.count; ++i) {
        const uint32_t* t = &tri_[kTriStride * i];
        const internal::TrianglePoint tp = internal::ClosestPointOnTriangle(
            p, VertexAt(pos, t[0]), VertexAt(pos, t[1]), VertexAt(pos, t[2]));
        const double d2 = Norm2(Sub(p, tp.point));
        const int32_t id = static_cast<int32_t>(t[3]);
        if (d2 < best_d2 ||
            (d2 == best_d2 && (best.triangle < 0 || id < best.triangle))) {
          best_d2 = d2;
          best = {id, tp.point, tp.bary, d2};
        }
      }
    } else {
      uint32_t near = node.first, far = node.first + 1;
      double dn = BoxDistance2(nodes_[near], p),
             df = BoxDistance2(nodes_[far], p);
      if (df < dn) {
        std::swap(near, far);
        std::swap(dn, df);
      }
      if (df <= best_d2) {
        PrefetchBelow(nodes_[far], nodes_.data(), tri_.data());
        stack[sp++] = {far, df};
      }
      if (dn <= best_d2) {
        n = near;
        continue;
      }
    }
    do {
      if (sp == 0) return best;
      --sp;
    } while (stack[sp].key > best_d2);
    n = stack[sp].node;
  }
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
