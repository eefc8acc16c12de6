#include "core/smooth/worst_elements.h"

#include <algorithm>
#include <cmath>

#include "core/mesh/core_mesh.h"
#include "core/quality/hex_quality.h"

namespace hex::smooth {
namespace {

/** Corners of hex h (out-of-range nodes give NaN corners, which rate as degenerate). */
quality::HexPoints Corners(const HexMesh& m, std::size_t h) {
  quality::HexPoints p;
  for (int i = 0; i < 8; ++i) {
    const uint32_t v = m.hexes[8 * h + i];
    for (int a = 0; a < 3; ++a)
      p[i][a] = v < m.NodeCount() ? m.positions[3 * std::size_t{v} + a] : NAN;
  }
  return p;
}

/** Per node: 1 when it is on a boundary face of m. */
std::vector<uint8_t> BoundaryNodes(const HexMesh& m) {
  std::vector<uint8_t> on(m.NodeCount(), 0);
  for (uint32_t v : mesh::BoundaryQuads(m))
    if (v < on.size()) on[v] = 1;
  return on;
}

const char* Where(const HexMesh& m, std::size_t h, const mesh::NodeConstraints* c,
                  const std::vector<uint8_t>& boundary) {
  int most = 0;
  for (int i = 0; i < 8; ++i) {
    const uint32_t v = m.hexes[8 * h + i];
    if (v >= m.NodeCount()) continue;
    const int k = c ? c->kind[v] : (boundary[v] ? 1 : 0);
    most = std::max(most, k);
  }
  static const char* const kNames[4] = {"interior", "boundary", "cl", "cv"};
  return kNames[std::min(most, 3)];
}

}  // namespace

std::vector<WorstElement> WorstElements(const HexMesh& m, const mesh::NodeConstraints* c,
                                        std::size_t count) {
  if (c && c->size() != m.NodeCount()) c = nullptr;
  std::vector<std::pair<double, uint32_t>> rated(m.HexCount());
  for (std::size_t h = 0; h < m.HexCount(); ++h) {
    const double sj = quality::ScaledJacobian(Corners(m, h));
    rated[h] = {std::isnan(sj) ? -2.0 : sj, static_cast<uint32_t>(h)};
  }
  const std::size_t k = std::min(count, rated.size());
  std::partial_sort(rated.begin(), rated.begin() + k, rated.end());
  const std::vector<uint8_t> boundary = c ? std::vector<uint8_t>{} : BoundaryNodes(m);
  std::vector<WorstElement> out;
  for (std::size_t i = 0; i < k; ++i) {
    const uint32_t h = rated[i].second;
    // NaN corners rate as 0, as quality::Summarize counts them (but sort first).
    out.push_back({h, rated[i].first < -1 ? 0.0 : rated[i].first, quality::Condition(Corners(m, h)),
                   Where(m, h, c, boundary)});
  }
  return out;
}

}  // namespace hex::smooth
