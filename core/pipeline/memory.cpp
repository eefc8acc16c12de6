#include "core/pipeline/memory.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#if defined(__EMSCRIPTEN__)
#include <emscripten/heap.h>
#elif defined(__unix__) || defined(__APPLE__)
#include <unistd.h>
#endif

namespace hex::pipeline {
namespace {

// Peak bytes per grid cell (a) and per core hex (b) of a run through the core stage, fitted
// as a * grid cells + b * core hexes to the peak resident memory of the command line
// (/usr/bin/time -v, "Maximum resident set size"; README, "Memory"):
//   native: sphere 4.17M cells / 2.04M core hexes 701 MiB, homer 4.25M / 0.33M 465 MiB,
//           plate 0.85M / 0.75M 215 MiB  ->  a ~ 103, b ~ 150; rounded up to 110 and 170;
//   WebAssembly (node tools/hexmesh.mjs, less node's own 40 MB): homer 4.25M / 0.33M 683 MB,
//           plate 0.85M / 0.75M 278 MB -> a ~ 145, b ~ 206; fan 7.97M / 0.10M 980 MB
//           (123 per cell) agrees. Rounded up to 150 and 210. The WASM heap never shrinks
//           and vectors that grow leave holes in it, hence more than native.
#if defined(__EMSCRIPTEN__)
constexpr CellCost kGridCost = {150, 0};
constexpr CellCost kCoreCost = {150, 210};
#else
constexpr CellCost kGridCost = {110, 0};
constexpr CellCost kCoreCost = {110, 170};
#endif
constexpr double kFixedBytes = 64.0 * 1024 * 1024;  ///< code, stack, small tables, the report

/** "5.1 GB": bytes in decimal gigabytes with two significant digits (MB below 1 GB). */
std::string Gigabytes(double bytes) {
  char buf[32];
  if (bytes >= 1e9) {
    std::snprintf(buf, sizeof buf, "%.1f GB", bytes / 1e9);
  } else {
    std::snprintf(buf, sizeof buf, "%.0f MB", bytes / 1e6);
  }
  return buf;
}

/** n rounded down to two significant digits ("9300000"), so advice is a round figure. */
long long RoundDown2(double n) {
  if (n < 100) return static_cast<long long>(std::floor(n));
  double scale = std::pow(10.0, std::floor(std::log10(n)) - 1);
  return static_cast<long long>(std::floor(n / scale) * scale);
}

const char* Where() {
#if defined(__EMSCRIPTEN__)
  return "the WebAssembly heap";
#else
  return "this machine's memory";
#endif
}

/** Deepest level (<= max_level) whose uniform grid stays within `limit` cells. */
int LevelWithin(double coarse_cells, int max_level, double limit) {
  int level = 0;
  for (double c = coarse_cells; level < max_level && c * 27 <= limit; c *= 27) ++level;
  return level;
}

}  // namespace

CellCost BytesPerCell(Stage stage) { return stage == Stage::kGrid ? kGridCost : kCoreCost; }

double EstimateBytes(double cells, Stage stage, double inside_fraction) {
  const CellCost c = BytesPerCell(stage);
  const double inside = std::min(1.0, std::max(0.0, inside_fraction));
  return kFixedBytes + cells * (c.per_grid_cell + inside * c.per_core_hex);
}

double AvailableBytes() {
#if defined(__EMSCRIPTEN__)
  // 4 GiB of address space, but a run was seen to end in bad_alloc at 2.5 GB of it (one
  // large vector cannot find a contiguous block once the heap is fragmented): plan for 55 %.
  return 0.55 * static_cast<double>(emscripten_get_heap_max());
#elif defined(_SC_PHYS_PAGES) && defined(_SC_PAGESIZE)
  return static_cast<double>(sysconf(_SC_PHYS_PAGES)) * static_cast<double>(sysconf(_SC_PAGESIZE));
#else
  return 16e9;
#endif
}

double MaxGridCells(double coarse_cells, const MeshOptions& o) {
  return coarse_cells * std::pow(27.0, LevelWithin(coarse_cells, o.max_level, o.max_cells));
}

Status CheckGridMemory(double coarse_cells, double inside_fraction, const MeshOptions& o,
                       double available, std::string* message) {
  // A coarse grid over the budget is refused by the grid stage's own budget check.
  if (coarse_cells > o.max_cells) return Status::kOk;
  const double cells = MaxGridCells(coarse_cells, o);
  const double need = EstimateBytes(cells, Stage::kCore, inside_fraction);
  if (need <= available) return Status::kOk;
  const double per_cell = EstimateBytes(1, Stage::kCore, inside_fraction) - kFixedBytes;
  const double fit = (available - kFixedBytes) / per_cell;
  // The budget is what stops refinement when --max-level would allow one more level.
  const bool by_budget = LevelWithin(coarse_cells, o.max_level, o.max_cells) < o.max_level;
  const int level = LevelWithin(coarse_cells, o.max_level, fit);
  std::string advice;
  if (fit < coarse_cells) {
    advice = "use a larger --size";
  } else if (by_budget) {
    advice = "lower --max-cells to " + std::to_string(RoundDown2(fit)) + " or less";
  } else {
    advice = "lower --max-level to " + std::to_string(level) + " or --max-cells to " +
             std::to_string(RoundDown2(fit));
  }
  *message = "this run may need about " + Gigabytes(need) + " of memory (up to " +
             std::to_string(static_cast<long long>(cells)) + " grid cells at about " +
             std::to_string(static_cast<int>(std::lround(per_cell))) +
             " bytes each), more than the " + Gigabytes(available) + " this build can use (" +
             Where() + "); " + advice;
  return Status::kTooLarge;
}

}  // namespace hex::pipeline
