// libFuzzer target: arbitrary bytes -> ReadStl -> RepairSurface. Any crash,
// leak, hang or sanitizer report is a bug; every input must end in a Status
// with a message.
#include <cstddef>
#include <cstdint>
#include <cstdlib>

#include "core/geometry/surface_repair.h"
#include "core/io/stl.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  hex::io::StlReadOptions options;
  options.max_triangles =
      200'000;  // keeps each run fast; the limit path is exercised too
  const hex::io::StlReadResult read = hex::io::ReadStl(data, size, options);
  if (read.status != hex::Status::kOk) {
    if (read.message.empty()) std::abort();  // every failure must say why
    return 0;
  }
  if (read.soup.corners.empty() || read.soup.corners.size() % 9 != 0)
    std::abort();
  const hex::geometry::RepairResult repaired =
      hex::geometry::RepairSurface(read.soup);
  if (repaired.status != hex::Status::kOk && repaired.message.empty())
    std::abort();
  if (repaired.status == hex::Status::kOk) {
    const hex::Surface& s = repaired.surface;
    if (s.neighbors.size() != s.triangles.size() ||
        s.source.size() != s.TriangleCount() ||
        s.shell.size() != s.TriangleCount()) {
      std::abort();
    }
    for (uint32_t v : s.triangles) {
      if (v >= s.VertexCount()) std::abort();
    }
  }
  return 0;
}
