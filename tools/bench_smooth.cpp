// Benchmark of the quality stage (core/smooth) on a synthetic "matched" mesh: an n^3 block
// of the unit box whose boundary nodes are constrained to the box's faces, edges and
// corners, with the outer two layers of nodes perturbed (as boundary matching leaves
// them) and a few folded elements. Prints the time, the moves and the quality before and
// after. Usage: hexmesh_bench_smooth [n=100] [iterations=20] [laplacian sweeps=5]
// [global untangling=1]
// (n=100: 1M hexes)
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <ctime>

#include "core/features/features.h"
#include "core/geometry/bvh.h"
#include "core/quality/hex_quality.h"
#include "core/smooth/smooth.h"
#include "tests/unit/common/shapes.h"

namespace {

using hex::HexMesh;

/** Deterministic numbers in [-1, 1]. */
double Next(uint64_t* s) {
  *s = *s * 6364136223846793005ull + 1442695040888963407ull;
  return double(*s >> 11) / double(1ull << 53) * 2 - 1;
}

/** Kind (faces the node is on) and id of a node of the block, by box geometry: SF, curve
 * and corner ids are looked up from the features with the BVH / brute force. */
void Classify(const hex::features::Features& f, const hex::Surface& s,
              const hex::geometry::Bvh& bvh, const double p[3], int on, uint8_t* kind,
              uint32_t* id) {
  *kind = static_cast<uint8_t>(on);
  *id = 0;
  if (on == 1) *id = f.surface_id[bvh.Closest({p[0], p[1], p[2]}).triangle];
  if (on == 2) {
    for (uint32_t c = 0; c < f.CurveCount(); ++c) {
      const uint32_t a = f.curve_vertices[f.curve_offsets[c]], b = f.curve_vertices[f.curve_offsets[c] + 1];
      int same = 0;  // the edge's fixed coordinates equal the node's
      for (int k = 0; k < 3; ++k) {
        const double xa = s.positions[3 * a + k], xb = s.positions[3 * b + k];
        same += xa == xb && xa == p[k];
      }
      if (same == 2) *id = c;
    }
  }
  if (on == 3)
    for (uint32_t c = 0; c < f.corners.size(); ++c) {
      const double* q = &s.positions[3 * f.corners[c]];
      if (q[0] == p[0] && q[1] == p[1] && q[2] == p[2]) *id = c;
    }
}

}  // namespace

int main(int argc, char** argv) {
  const int n = argc > 1 ? std::atoi(argv[1]) : 100;
  const int iterations = argc > 2 ? std::atoi(argv[2]) : 20;
  const int laplacian = argc > 3 ? std::atoi(argv[3]) : 5;
  const bool elastic = argc > 4 ? std::atoi(argv[4]) != 0 : true;  // the global untangling
  hex::Surface s = hex::testing::Box({0, 0, 0}, {1, 1, 1});
  hex::testing::FinishSurface(&s);
  const hex::features::Features f = hex::features::IdentifyFeatures(s, {});
  const hex::geometry::Bvh bvh(s);
  HexMesh m;
  hex::mesh::NodeConstraints c;
  uint64_t seed = 7;
  const double h = 1.0 / n;
  for (int k = 0; k <= n; ++k)
    for (int j = 0; j <= n; ++j)
      for (int i = 0; i <= n; ++i) {
        const int ijk[3] = {i, j, k};
        double p[3];
        int on = 0, depth = n;
        for (int a = 0; a < 3; ++a) {
          p[a] = ijk[a] * h;
          on += ijk[a] == 0 || ijk[a] == n;
          depth = std::min(depth, std::min(ijk[a], n - ijk[a]));
        }
        uint8_t kind;
        uint32_t id;
        Classify(f, s, bvh, p, on, &kind, &id);
        for (int a = 0; a < 3; ++a) {
          const bool fixed = ijk[a] == 0 || ijk[a] == n;
          if (!fixed && depth <= 2) p[a] += 0.35 * h * Next(&seed);
          m.positions.push_back(p[a]);
        }
        c.kind.push_back(kind);
        c.id.push_back(id);
      }
  auto node = [n](int i, int j, int k) { return uint32_t((k * (n + 1) + j) * (n + 1) + i); };
  for (int k = 0; k < n; ++k)
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) {
        m.hexes.insert(m.hexes.end(), {node(i, j, k), node(i + 1, j, k), node(i + 1, j + 1, k),
                                       node(i, j + 1, k), node(i, j, k + 1), node(i + 1, j, k + 1),
                                       node(i + 1, j + 1, k + 1), node(i, j + 1, k + 1)});
        m.level.push_back(0);
        m.origin.push_back(1);
      }
  // Fold a few elements of the boundary layers: push a node through its +x neighbour.
  for (int t = 0; t < 10; ++t) {
    const int i = 1 + (t * 7) % (n - 2), j = 1 + (t * 13) % (n - 2);
    m.positions[3 * node(i, j, 1)] += 1.3 * h;
  }
  const hex::quality::QualitySummary q0 = hex::quality::Summarize(m, nullptr);
  hex::smooth::ImproveOptions o;
  o.iterations = iterations;
  o.laplacian_sweeps = laplacian;
  o.elastic = elastic;
  const auto t0 = std::chrono::steady_clock::now();
  const std::clock_t c0 = std::clock();
  const hex::smooth::ImproveResult r = hex::smooth::ImproveQuality(m, c, s, f, bvh, o, nullptr);
  const double sec = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const double cpu = double(std::clock() - c0) / CLOCKS_PER_SEC;
  const hex::quality::QualitySummary q1 = hex::quality::Summarize(r.mesh, nullptr);
  std::printf("| hexes | seconds (CPU / wall) | sweeps | moves (untangle/laplace/opt) | nodes moved | inverted | min SJ | mean SJ | cond in [1,2] |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|\n");
  std::printf("| %zu input | | | | | %zu | %.4f | %.4f | %.4f |\n", m.HexCount(), q0.inverted,
              q0.min_scaled_jacobian, q0.mean_scaled_jacobian, q0.condition_in_1_2_fraction);
  std::printf("| %zu improved | %.2f / %.2f | %d | %zu (%zu/%zu/%zu) | %zu | %zu | %.4f | %.4f | %.4f |\n",
              r.mesh.HexCount(), cpu, sec, r.stats.sweeps, r.stats.moves, r.stats.untangle_moves,
              r.stats.laplacian_moves, r.stats.optimisation_moves, r.stats.nodes_moved,
              q1.inverted, q1.min_scaled_jacobian, q1.mean_scaled_jacobian,
              q1.condition_in_1_2_fraction);
  // FNV-1a over the bytes of the improved positions: equal natively and in WebAssembly.
  uint64_t hash = 1469598103934665603ull;
  const unsigned char* bytes = reinterpret_cast<const unsigned char*>(r.mesh.positions.data());
  for (std::size_t i = 0; i < r.mesh.positions.size() * sizeof(double); ++i)
    hash = (hash ^ bytes[i]) * 1099511628211ull;
  std::printf("global untangling: %s, %zu hexes in its region, %d iterations, %zu folded hexes before, %zu after\n",
              r.stats.elastic_kept ? "kept" : "not kept", r.stats.elastic_region_hexes,
              r.stats.elastic_iterations, r.stats.elastic_folds_before, r.stats.elastic_folds_after);
  std::printf("positions hash %016llx\n", static_cast<unsigned long long>(hash));
  return r.status == hex::Status::kOk ? 0 : 1;
}
