// Test helper: a Surface from triangles given by corner coordinates, with an exact weld and
// neighbours from an edge map (open edge: 1 triangle, non-manifold: 3+), independent of the
// project's repair code (which is tested on its own).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>
#include <map>
#include <numeric>
#include <utility>
#include <vector>

#include "core/geometry/vec3.h"
#include "core/types.h"

namespace hex::testing {

class SurfaceBuilder {
 public:
  using P3 = geometry::Vec3;
  /** Adds triangle abc; flipped when its normal points against `outward` (if non-zero). */
  void Add(P3 a, P3 b, P3 c, P3 outward = {0, 0, 0}) {
    using geometry::Cross, geometry::Dot, geometry::Sub;
    if (Dot(Cross(Sub(b, a), Sub(c, a)), outward) < 0) std::swap(b, c);
    uint32_t ia = Vertex(a), ib = Vertex(b), ic = Vertex(c);
    if (ia == ib || ib == ic || ia == ic) return;
    s_.triangles.insert(s_.triangles.end(), {ia, ib, ic});
  }
  void AddQuad(P3 a, P3 b, P3 c, P3 d, P3 outward) {
    Add(a, b, c, outward);
    Add(a, c, d, outward);
  }
  Surface Build() {
    std::map<std::pair<uint32_t, uint32_t>, std::vector<uint32_t>> edges;
    std::size_t nt = s_.triangles.size() / 3;
    for (uint32_t t = 0; t < nt; ++t)
      for (int k = 0; k < 3; ++k) edges[Key(t, k)].push_back(3 * t + k);
    s_.neighbors.assign(3 * nt, Surface::kOpenEdge);
    for (const auto& [key, uses] : edges) {
      if (uses.size() == 2) {
        s_.neighbors[uses[0]] = static_cast<int32_t>(uses[1] / 3);
        s_.neighbors[uses[1]] = static_cast<int32_t>(uses[0] / 3);
      } else if (uses.size() > 2) {
        for (uint32_t u : uses) s_.neighbors[u] = Surface::kNonManifoldEdge;
      }
    }
    s_.shell.assign(nt, 0);
    s_.source.resize(nt);
    std::iota(s_.source.begin(), s_.source.end(), 0u);
    return s_;
  }

 private:
  uint32_t Vertex(const P3& p) {
    auto [it, fresh] = index_.emplace(p, static_cast<uint32_t>(index_.size()));
    if (fresh) s_.positions.insert(s_.positions.end(), p.begin(), p.end());
    return it->second;
  }
  std::pair<uint32_t, uint32_t> Key(uint32_t t, int k) const {
    uint32_t a = s_.triangles[3 * t + k], b = s_.triangles[3 * t + (k + 1) % 3];
    return {std::min(a, b), std::max(a, b)};
  }
  std::map<P3, uint32_t> index_;
  Surface s_;
};

/** Bounding box of a surface's vertices. */
inline Box3 BoundsOf(const Surface& s) {
  Box3 b;
  for (std::size_t v = 0; v < s.VertexCount(); ++v)
    for (int a = 0; a < 3; ++a) {
      b.min[a] = std::min(b.min[a], s.positions[3 * v + a]);
      b.max[a] = std::max(b.max[a], s.positions[3 * v + a]);
    }
  return b;
}

/** Minimal binary STL reader + exact weld (the project's reader is tested on its own). */
inline bool LoadBinaryStl(const std::string& path, Surface* out) {
  FILE* fp = std::fopen(path.c_str(), "rb");
  if (!fp) return false;
  std::vector<unsigned char> bytes;
  unsigned char buf[65536];
  std::size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, fp)) > 0)
    bytes.insert(bytes.end(), buf, buf + n);
  std::fclose(fp);
  if (bytes.size() < 84) return false;
  uint32_t count;
  std::memcpy(&count, &bytes[80], 4);
  if (bytes.size() != 84 + 50ull * count) return false;
  SurfaceBuilder b;
  for (uint32_t t = 0; t < count; ++t) {
    SurfaceBuilder::P3 c[3];
    for (int k = 0; k < 3; ++k)
      for (int a = 0; a < 3; ++a) {
        float v;
        std::memcpy(&v, &bytes[84 + 50ull * t + 12 + 12 * k + 4 * a], 4);
        c[k][a] = v;
      }
    b.Add(c[0], c[1], c[2]);
  }
  *out = b.Build();
  return true;
}

/** UV sphere of radius 1 with `lon` x `lat` quads (fans at the poles), outward. */
inline Surface UvSphere(int lon, int lat) {
  SurfaceBuilder b;
  auto pt = [&](int i, int j) {
    if (j == 0) return SurfaceBuilder::P3{0, 0, 1};
    if (j == lat) return SurfaceBuilder::P3{0, 0, -1};
    double th = 3.14159265358979323846 * j / lat, ph = 2 * 3.14159265358979323846 * (i % lon) / lon;
    return SurfaceBuilder::P3{std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph),
              std::cos(th)};
  };
  for (int i = 0; i < lon; ++i)
    for (int j = 0; j < lat; ++j) {
      SurfaceBuilder::P3 c = pt(i, j);  // convex: the vertex direction is outward
      b.Add(pt(i, j), pt(i + 1, j + 1), pt(i, j + 1), c);
      b.Add(pt(i, j), pt(i + 1, j), pt(i + 1, j + 1), c);
    }
  return b.Build();
}

}  // namespace hex::testing
