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

/// Peak bytes per grid cell of a run that goes up to `stage`, measured (README, "Memory"):
/// kGrid counts the grid, its hex mesh and the field's work arrays; kCore adds the core
/// classification and the core mesh while the grid is still held. Other stages return the
/// kCore figure (the later stages do not exist yet).
double BytesPerCell(Stage stage);

/// EstimateBytes(cells, stage) = cells * BytesPerCell(stage) + a fixed overhead (code,
/// surface, BVH are counted by the caller's model size, not here).
double EstimateBytes(double cells, Stage stage);

/// Memory this build can use: the WebAssembly heap limit (4 GiB, less a reserve for the
/// surface, the BVH and heap fragmentation), or natively the machine's physical memory.
double AvailableBytes();

/// The most grid cells the grid stage can make for these options: the coarse grid refined
/// to the deepest level that both --max-level and --max-cells allow (the same rule as
/// field::ChooseUniformLevel). `coarse_cells` is grid::CoarseCellCount.
double MaxGridCells(double coarse_cells, const MeshOptions& o);

/// kOk, or kTooLarge with *message ("this run may need about 5.1 GB ...; lower --max-cells
/// to 9000000 or --max-level to 2") when a run that goes through the core stage with up to
/// MaxGridCells cells would not fit in `available` bytes. Option names are CLI flags; the
/// web app maps them to its form fields.
Status CheckGridMemory(double coarse_cells, const MeshOptions& o, double available,
                       std::string* message);

}  // namespace hex::pipeline
