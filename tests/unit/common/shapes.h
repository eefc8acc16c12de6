// Test helpers: small closed surfaces generated in code (no file I/O), with adjacency.
#pragma once

#include <array>
#include <cmath>
#include <map>
#include <utility>
#include <vector>

#include "core/types.h"

namespace hex::testing {

/** Fills Surface::neighbors and shell (single shell per connected set) by brute force. */
inline void FinishSurface(Surface* s) {
  std::size_t nt = s->TriangleCount();
  std::map<std::pair<uint32_t, uint32_t>, std::vector<uint32_t>> edges;
  for (uint32_t t = 0; t < nt; ++t)
    for (int k = 0; k < 3; ++k) {
      uint32_t a = s->triangles[3 * t + k], b = s->triangles[3 * t + (k + 1) % 3];
      edges[{std::min(a, b), std::max(a, b)}].push_back(t);
    }
  s->neighbors.assign(3 * nt, Surface::kOpenEdge);
  for (uint32_t t = 0; t < nt; ++t)
    for (int k = 0; k < 3; ++k) {
      uint32_t a = s->triangles[3 * t + k], b = s->triangles[3 * t + (k + 1) % 3];
      const auto& ts = edges[{std::min(a, b), std::max(a, b)}];
      if (ts.size() == 2) s->neighbors[3 * t + k] = static_cast<int32_t>(ts[0] == t ? ts[1] : ts[0]);
      if (ts.size() > 2) s->neighbors[3 * t + k] = Surface::kNonManifoldEdge;
    }
  s->source.resize(nt);
  for (uint32_t t = 0; t < nt; ++t) s->source[t] = t;
  s->shell.assign(nt, 0);
}

/** Appends another surface's vertices and triangles (as a separate shell). */
inline void Append(Surface* s, const Surface& o) {
  uint32_t base = static_cast<uint32_t>(s->VertexCount());
  s->positions.insert(s->positions.end(), o.positions.begin(), o.positions.end());
  for (uint32_t v : o.triangles) s->triangles.push_back(v + base);
}

/** Axis-aligned box [lo, hi], 12 outward triangles. */
inline Surface Box(std::array<double, 3> lo, std::array<double, 3> hi) {
  Surface s;
  for (int c = 0; c < 8; ++c) {
    s.positions.push_back(c & 1 ? hi[0] : lo[0]);
    s.positions.push_back(c & 2 ? hi[1] : lo[1]);
    s.positions.push_back(c & 4 ? hi[2] : lo[2]);
  }
  // Corner bit index: x = 1, y = 2, z = 4. Quads counter-clockwise seen from outside.
  const int quads[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4},
                           {2, 6, 7, 3}, {1, 3, 7, 5}, {0, 4, 6, 2}};
  for (const auto& q : quads) {
    s.triangles.insert(s.triangles.end(), {uint32_t(q[0]), uint32_t(q[1]), uint32_t(q[2])});
    s.triangles.insert(s.triangles.end(), {uint32_t(q[0]), uint32_t(q[2]), uint32_t(q[3])});
  }
  return s;
}

/** Closed outward torus around the z axis: 2 * nu * nv triangles, radii `major` and
 * `minor`. Positions and triangles only (FinishSurface adds adjacency). */
inline Surface Torus(int nu, int nv, double major = 1.0, double minor = 0.35) {
  constexpr double kTwoPi = 6.28318530717958647692;
  Surface s;
  for (int i = 0; i < nu; ++i)
    for (int j = 0; j < nv; ++j) {
      const double u = kTwoPi * i / nu, v = kTwoPi * j / nv;
      const double rr = major + minor * std::cos(v);
      s.positions.insert(s.positions.end(),
                         {rr * std::cos(u), rr * std::sin(u), minor * std::sin(v)});
    }
  auto id = [&](int i, int j) { return static_cast<uint32_t>((i % nu) * nv + (j % nv)); };
  for (int i = 0; i < nu; ++i)
    for (int j = 0; j < nv; ++j) {
      const uint32_t a = id(i, j), b = id(i + 1, j), c = id(i + 1, j + 1), d = id(i, j + 1);
      s.triangles.insert(s.triangles.end(), {a, b, c, a, c, d});
    }
  return s;
}

/** UV sphere with outward triangles (poles as single vertices). */
inline Surface Sphere(std::array<double, 3> c, double r, int nu = 24, int nv = 12) {
  Surface s;
  auto add = [&](double x, double y, double z) {
    s.positions.insert(s.positions.end(), {c[0] + r * x, c[1] + r * y, c[2] + r * z});
  };
  add(0, 0, -1);
  for (int j = 1; j < nv; ++j)
    for (int i = 0; i < nu; ++i) {
      double th = M_PI * j / nv - M_PI / 2, ph = 2 * M_PI * i / nu;
      add(std::cos(th) * std::cos(ph), std::cos(th) * std::sin(ph), std::sin(th));
    }
  add(0, 0, 1);
  uint32_t top = static_cast<uint32_t>(s.VertexCount() - 1);
  auto ring = [&](int j, int i) { return uint32_t(1 + (j - 1) * nu + (i % nu)); };
  for (int i = 0; i < nu; ++i) s.triangles.insert(s.triangles.end(), {0u, ring(1, i + 1), ring(1, i)});
  for (int j = 1; j + 1 < nv; ++j)
    for (int i = 0; i < nu; ++i) {
      s.triangles.insert(s.triangles.end(), {ring(j, i), ring(j, i + 1), ring(j + 1, i + 1)});
      s.triangles.insert(s.triangles.end(), {ring(j, i), ring(j + 1, i + 1), ring(j + 1, i)});
    }
  for (int i = 0; i < nu; ++i)
    s.triangles.insert(s.triangles.end(), {top, ring(nv - 1, i), ring(nv - 1, i + 1)});
  return s;
}

/** Prism over a simple polygon (counter-clockwise seen from +z, xy pairs) from z0 to z1:
 * side quads as 2 triangles each, caps fanned from polygon vertex 0 (which must see every
 * other vertex: any vertex of a convex polygon, the reflex vertex of an L). */
inline Surface Prism(const std::vector<std::array<double, 2>>& poly, double z0, double z1) {
  Surface s;
  const uint32_t n = static_cast<uint32_t>(poly.size());
  for (double z : {z0, z1})
    for (const auto& p : poly) s.positions.insert(s.positions.end(), {p[0], p[1], z});
  for (uint32_t i = 0; i < n; ++i) {
    uint32_t j = (i + 1) % n;
    s.triangles.insert(s.triangles.end(), {i, j, j + n, i, j + n, i + n});
  }
  for (uint32_t i = 1; i + 1 < n; ++i) {
    s.triangles.insert(s.triangles.end(), {0u, i + 1, i});              // bottom, facing -z
    s.triangles.insert(s.triangles.end(), {n, n + i, n + i + 1});        // top, facing +z
  }
  return s;
}

/** Regular n-gon of radius r around (cx, cy), counter-clockwise. */
inline std::vector<std::array<double, 2>> RegularPolygon(int n, double r, double cx = 0,
                                                        double cy = 0) {
  std::vector<std::array<double, 2>> p;
  for (int i = 0; i < n; ++i)
    p.push_back({cx + r * std::cos(2 * M_PI * i / n), cy + r * std::sin(2 * M_PI * i / n)});
  return p;
}

/** Block [lo, hi] with a square through hole [hole_lo, hole_hi] along z (the hole's xy
 * inside the block's): a genus-1 closed surface, 8 triangles per cap, 2 per side face. */
inline Surface BlockWithHole(std::array<double, 3> lo, std::array<double, 3> hi,
                             std::array<double, 2> hole_lo, std::array<double, 2> hole_hi) {
  Surface s;
  const double ox[4] = {lo[0], hi[0], hi[0], lo[0]}, oy[4] = {lo[1], lo[1], hi[1], hi[1]};
  const double ix[4] = {hole_lo[0], hole_hi[0], hole_hi[0], hole_lo[0]};
  const double iy[4] = {hole_lo[1], hole_lo[1], hole_hi[1], hole_hi[1]};
  // Vertex ids: outer ring 0-3 (bottom) 4-7 (top); inner ring 8-11 (bottom) 12-15 (top).
  for (double z : {lo[2], hi[2]})
    for (int i = 0; i < 4; ++i) s.positions.insert(s.positions.end(), {ox[i], oy[i], z});
  for (double z : {lo[2], hi[2]})
    for (int i = 0; i < 4; ++i) s.positions.insert(s.positions.end(), {ix[i], iy[i], z});
  auto quad = [&](uint32_t a, uint32_t b, uint32_t c, uint32_t d) {
    s.triangles.insert(s.triangles.end(), {a, b, c, a, c, d});
  };
  for (uint32_t i = 0; i < 4; ++i) {
    uint32_t j = (i + 1) % 4;
    quad(i, j, j + 4, i + 4);               // outer side, facing out
    quad(8 + j, 8 + i, 12 + i, 12 + j);     // hole side, facing into the hole
    quad(4 + i, 4 + j, 12 + j, 12 + i);     // top ring, facing +z
    quad(j, i, 8 + i, 8 + j);               // bottom ring, facing -z
  }
  return s;
}

}  // namespace hex::testing
