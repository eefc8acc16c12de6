// What a run will need in memory, estimated before anything large is allocated, against
// what this build can have (the WebAssembly heap limit, or the machine's memory natively).
// A run that cannot fit stops at once with Status::kTooLarge and a message that says how
// much is needed and which option to change, instead of failing with bad_alloc later.
#pragma once

#include <string>

#include "core/pipeline/options.h"
#include "core/pipeline/pipeline.h"
#include "core/types.h"

namespace hex::pipeline {

/// Peak bytes of a run that goes up to `stage`, per grid cell and per core hex, measured
/// with /usr/bin/time -v (README, "Memory"): every grid cell costs the grid, its hex mesh
/// and the field's work arrays; every cell that ends up in the core adds the core
/// classification, the core mesh and its quality while the grid is still held (kCore; the
/// later stages do not exist yet and count as kCore).
struct CellCost {
  double per_grid_cell = 0;
  double per_core_hex = 0;
};
CellCost BytesPerCell(Stage stage);

/// Peak bytes for `cells` grid cells of which `inside_fraction` (0..1) end up in the core:
/// cells * (per_grid_cell + inside_fraction * per_core_hex) plus a fixed overhead. The
/// surface, BVH and field are not counted (they are small next to a grid that is too big).
double EstimateBytes(double cells, Stage stage, double inside_fraction = 1.0);

/// Memory this build can use: the WebAssembly heap limit (4 GiB, less a reserve for the
/// surface, the BVH and heap fragmentation), or natively the machine's physical memory.
double AvailableBytes();

/// The most grid cells the grid stage can make for these options: the coarse grid refined
/// to the deepest level that both --max-level and --max-cells allow (the same rule as
/// field::ChooseUniformLevel). `coarse_cells` is grid::CoarseCellCount.
double MaxGridCells(double coarse_cells, const MeshOptions& o);

/// kOk, or kTooLarge with *message ("this run may need about 5.1 GB ...; lower --max-cells
/// to 9000000 or --max-level to 2") when a run that goes through the core stage with up to
/// MaxGridCells cells, `inside_fraction` of them in the core (the solid's volume over the
/// grid box's), would not fit in `available` bytes. Option names are CLI flags; the web
/// app maps them to its form fields. A coarse grid already over --max-cells is left to the
/// grid stage's own budget check.
Status CheckGridMemory(double coarse_cells, double inside_fraction, const MeshOptions& o,
                       double available, std::string* message);

}  // namespace hex::pipeline
