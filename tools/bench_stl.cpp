// Benchmark: STL read throughput on a generated 1M-triangle binary STL (target >= 150 MB/s
// native) and surface repair time. Prints one table row per measurement.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <vector>

#include "core/geometry/surface_repair.h"
#include "core/io/stl.h"

namespace {

double Now() {
  using namespace std::chrono;
  return duration<double>(steady_clock::now().time_since_epoch()).count();
}

/** Binary STL of a closed torus tessellated into about `target` triangles. */
std::vector<uint8_t> TorusStl(int target) {
  int nu = static_cast<int>(std::sqrt(target / 2.0)), nv = nu;
  std::vector<uint8_t> b(84 + 50 * static_cast<std::size_t>(2 * nu * nv), 0);
  uint32_t count = 2 * nu * nv;
  std::memcpy(&b[80], &count, 4);
  auto point = [&](int i, int j, float* p) {
    double u = 2 * M_PI * (i % nu) / nu, v = 2 * M_PI * (j % nv) / nv;
    p[0] = static_cast<float>((2 + std::cos(v)) * std::cos(u));
    p[1] = static_cast<float>((2 + std::cos(v)) * std::sin(u));
    p[2] = static_cast<float>(std::sin(v));
  };
  std::size_t off = 84;
  for (int i = 0; i < nu; ++i)
    for (int j = 0; j < nv; ++j) {
      int quad[4][2] = {{i, j}, {i + 1, j}, {i + 1, j + 1}, {i, j + 1}};
      int tris[2][3] = {{0, 1, 2}, {0, 2, 3}};
      for (auto& t : tris) {
        float rec[12] = {0};
        for (int c = 0; c < 3; ++c) point(quad[t[c]][0], quad[t[c]][1], rec + 3 + 3 * c);
        std::memcpy(&b[off], rec, 48);
        off += 50;
      }
    }
  return b;
}

}  // namespace

int main() {
  std::vector<uint8_t> stl = TorusStl(1'000'000);
  double mb = stl.size() / 1e6;
  double best = 1e30;
  hex::io::StlReadResult r;
  for (int rep = 0; rep < 5; ++rep) {
    double t0 = Now();
    r = hex::io::ReadStl(stl.data(), stl.size());
    best = std::min(best, Now() - t0);
  }
  if (r.status != hex::Status::kOk) {
    std::fprintf(stderr, "read failed: %s\n", r.message.c_str());
    return 1;
  }
  double t0 = Now();
  hex::geometry::RepairResult rep = hex::geometry::RepairSurface(r.soup);
  double t_repair = Now() - t0;
  std::printf("| benchmark | triangles | MB | seconds | rate |\n|---|---|---|---|---|\n");
  std::printf("| stl_read_binary (best of 5) | %zu | %.1f | %.4f | %.0f MB/s |\n", r.soup.Count(),
              mb, best, mb / best);
  std::printf("| surface_repair | %zu | %.1f | %.4f | %.2f Mtri/s |\n", rep.surface.TriangleCount(),
              mb, t_repair, r.soup.Count() / t_repair / 1e6);
  return 0;
}
