// The refinement field (Zhang & Huang, "A density control based adaptive
// hexahedral mesh generation algorithm", section 2.2): the data the grid stage
// consumes to decide which cells to refine. Three criteria mark a grid cell (a
// leaf of grid::Grid) for refinement:
//
// Curvature: source points are added where two edge-adjacent triangles'
// normals differ by more than eps (--curvature-angle, default 5 deg), for
// edges that are not CL: on the edge's two end vertices when neither lies on a
// CL, otherwise along the edge (n = round(edge length / shortest edge of the
// two triangles), n >= 1, at parameters (i + 0.5) / n). A cell holding more
// than one source point is marked.
//
// Thickness: "at least three element layers across every part of the solid":
// every straddling cell (closed box overlaps the surface) must touch (share at
// least a corner with) an interior cell (no surface overlap, centre inside) of
// its own size. On a uniform grid those are its 26 neighbours; on a mixed grid
// such a cell may lie inside a coarser leaf or be refined further, and is
// tested as a box all the same: the rule counts layers of the local cell size
// (judging by the coarser leaf instead would make refining the thin cell never
// help, since the coarse neighbour keeps straddling). min_layers = 3 is exactly
// that rule; min_layers <= 2 switches it off. Cells within two cells (of their
// own size) of a CL are exempt: a wedge at a crease looks the same at every
// scale, so no refinement could meet the rule there. min_layers = k > 3 asks, for one
// of the 26 directions d, that the cells of its size at ijk + j * d (j = 1 ..
// k - 2) are all interior. The local wall thickness (rays along -normal from
// points spread over the triangles by area, shape-diameter style) is measured
// too, so that ChooseUniformLevel and the adaptive grid's up-front step
// can guess the level (cell edge <= thickness / min_layers) before verifying.
//
// Sizing: a cell whose edge is larger than the size asked at its location is
// marked.
//
// Cells already at FieldOptions::max_level are never marked.
//
// Sizing file (--sizing FILE.json), every key optional:
//
//   {
//     "global": 0.5,
//     "surfaces": [{"id": 3, "size": 0.1}],
//     "curves": [{"id": 2, "size": 0.05}],
//     "boxes": [{"min": [0, 0, 0], "max": [1, 2, 3], "size": 0.2}]
//   }
//
// Sizes are model units (the STL's), finite and > 0. A cell is refined while
// its edge exceeds the smallest size that applies to it: "global" applies to
// every cell; a "surfaces" entry to cells overlapping a triangle of that SF
// (the "sf" id of --dump-features); a "curves" entry to cells crossed by a
// segment of that feature curve (the "curve" id of --dump-features); a "boxes"
// entry to cells overlapping the closed box (min <= max per axis). Cell edges
// shrink by 3 per level, so cells end at most the asked size (or at
// max_level). Unknown keys, a wrong type, a size <= 0 or a syntax error give
// Status kInvalidOption with the byte offset, line and column; ids that name
// no SF / curve give a "sizing_unknown_id" warning. Comments are not JSON and
// are rejected.
#pragma once

#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "core/features/features.h"
#include "core/geometry/bvh.h"
#include "core/grid/grid.h"
#include "core/types.h"

namespace hex::field {

/// Deepest 3-refinement level any field or grid accepts.
constexpr int kMaxLevel = 12;

struct FieldOptions {
  double curvature_angle_deg = 5;  ///< eps of the curvature criterion, degrees
  int min_layers = 3;       ///< thickness criterion (see the file comment)
  double alpha = 0.001;     ///< stop refining when marked / all < alpha
  double max_cells = 5e6;   ///< cell budget of the grid
  int max_level = 2;        ///< deepest level (0..kMaxLevel); never marked
  std::string sizing_json;  ///< the --sizing file's text ("" = none)
  /// ChooseUniformLevel: also require zero thickness-marked cells (not only the
  /// paper's ratio < alpha), so that every straddling cell has an interior
  /// neighbour. Off by default: sharp wedges and blade edges are thinner than
  /// any affordable uniform cell.
  bool strict_thickness = false;
  /// Thickness rays: about this many, spread over the surface by area (a
  /// triangle gets k^2 of them, k >= 1); with more triangles than this, one at
  /// every stride-th triangle's centroid.
  std::size_t max_thickness_samples = 50000;
  /// ChooseUniformLevel's guess uses this area-weighted quantile of the
  /// thickness.
  double thickness_quantile = 0.01;
};

struct SizingBox {
  Box3 box;
  double size = 0;
};
struct SizingEntry {
  uint32_t id = 0;
  double size = 0;
};
/// A parsed sizing file (see the file comment). 0 / empty = not given.
struct SizingSpec {
  double global = 0;
  std::vector<SizingEntry> surfaces;
  std::vector<SizingEntry> curves;
  std::vector<SizingBox> boxes;
  bool Empty() const {
    return global <= 0 && surfaces.empty() && curves.empty() && boxes.empty();
  }
};

/// Parses the sizing JSON text. Returns kOk (an empty or all-blank text gives
/// an empty spec) or kInvalidOption with *message naming the problem and where
/// ("sizing: expected ':' at byte 17 (line 2, column 9)").
Status ParseSizing(const std::string& json, SizingSpec* out,
                   std::string* message);

/// Everything the criteria need, independent of any grid.
struct RefinementField {
  Box3 bounds;                        ///< of the surface
  std::vector<double> source_points;  ///< 3 * #S curvature source points
  std::vector<double>
      sample_points;  ///< 3 * #K thickness samples (sub-triangle centroids)
  /// #K inward-ray wall thickness at each sample: distance along -normal until
  /// the ray leaves the solid (crossings counted, so overlapping shells measure
  /// their union); +inf when it never does (open surface).
  std::vector<float> sample_thickness;
  std::vector<float> sample_area;        ///< #K area the sample stands for
  std::vector<uint32_t> sample_surface;  ///< #K SF id of the sample's triangle
  double thickness_min = std::numeric_limits<double>::infinity();
  /// Area-weighted FieldOptions::thickness_quantile of the finite thickness
  /// samples.
  double thickness_estimate = std::numeric_limits<double>::infinity();
  std::vector<uint32_t>
      triangle_surface;  ///< #T SF id per triangle (per-SF sizing)
  std::vector<double> curve_segments;   ///< 6 * #E CL segments (a xyz, b xyz)
  std::vector<uint32_t> segment_curve;  ///< #E curve id per segment
  SizingSpec sizing;
  int min_layers = 3;
  int max_level = 2;
};

struct FieldResult {
  Status status = Status::kOk;
  std::string message;
  RefinementField field;
  std::vector<Warning> warnings;
};

/// Builds the field: curvature source points, thickness samples (one inward
/// ray per sampled triangle, up to 32 crossings), the sizing spec (parsed from
/// o.sizing_json). kInvalidOption for bad sizing JSON or out-of-range options
/// (curvature angle not in [0, 180), min_layers < 1, max_level not in [0, 12],
/// alpha not in [0, 1], max_cells < 1). `bvh` must be built from `s`; `f` from
/// `s`. `progress` is called every 1024 thickness rays (fraction of the rays
/// cast); when it returns false the result is kCancelled.
FieldResult BuildRefinementField(const Surface& s, const features::Features& f,
                                 const geometry::Bvh& bvh,
                                 const FieldOptions& o,
                                 const FractionFn& progress = nullptr);

/// Bits of MarkResult::why.
inline constexpr uint8_t kMarkedByCurvature = 1, kMarkedByThickness = 2,
                         kMarkedBySizing = 4;

struct MarkResult {
  Status status = Status::kOk;  ///< kCancelled when progress said stop
  std::vector<uint32_t>
      cells;         ///< indices into grid.cells of marked cells, ascending
  /// Per entry of `cells`: which criteria marked it (kMarkedBy* bits).
  std::vector<uint8_t> why;
  double ratio = 0;  ///< cells.size() / grid.cells.size() (0 for an empty grid)
  /// Cells marked by each criterion (a cell may count in several).
  std::size_t curvature = 0, thickness = 0, sizing = 0;
  std::size_t straddling = 0;  ///< straddling cells seen (all levels)
};

/// Cells of `grid` (any mix of levels; leaves must not overlap, and need not
/// cover the domain) that the criteria want refined. Whether a cell is marked
/// depends on that cell alone (its box, its level, the surface and the field),
/// not on the other leaves, so a subset of a grid's leaves can be marked on
/// its own with the same result. Cells at level >= o.max_level are never marked.
/// Deterministic. Cost: one box query per cell near the surface (hierarchically
/// pruned), one winding number per cell next to a straddling one. `progress`
/// is called once per level-0 slab while straddling cells are found and about
/// every 16k cells of the thickness test; when it returns false the result has
/// status kCancelled and no cells.
MarkResult MarkCells(const RefinementField& field, const grid::Grid& grid,
                     const geometry::Bvh& bvh, const FieldOptions& o,
                     const FractionFn& progress = nullptr);

struct LevelChoice {
  Status status = Status::kOk;  ///< kCancelled when progress said stop
  int level = 0;
  std::vector<Warning>
      warnings;      ///< "max_cells" / "max_level" when a cap stopped it
  double ratio = 0;  ///< marked / all at `level`
  std::size_t thickness = 0;  ///< thickness-marked cells at `level`
};

/// The level a uniform grid over `coarse` needs: the smallest L in
/// [0, o.max_level] with MarkCells(UniformGrid(coarse, L)).ratio < o.alpha
/// (and, with o.strict_thickness, no thickness-marked cell). The criteria are
/// evaluated at L = o.max_level too (no exemption there), so a cap is reported
/// truthfully. Never above the largest level within o.max_cells (warning
/// "max_cells"; level 0 even if over budget); when no level up to max_level
/// passes, the warning is "max_level". ratio / thickness describe `level`.
/// Guesses L from the thickness estimate, the global size and the source point
/// binning, then verifies on implicit uniform grids (no cell list is built),
/// moving down or up one level at a time. `progress` rises monotonically
/// (each level tried takes a share of what is left).
LevelChoice ChooseUniformLevel(const RefinementField& field,
                               const grid::Grid& coarse,
                               const geometry::Bvh& bvh, const FieldOptions& o,
                               const FractionFn& progress = nullptr);

/// Target level of every cell of `grid` from the field alone (no surface
/// queries): the finest of the thickness level (edge <= local min thickness /
/// min_layers, over the samples in the cell), the sizing level (global, boxes,
/// per-SF / per-curve sizes at the samples in the cell) and the cell's level +
/// 1 when it holds more than one source point; clamped to [cell level,
/// max_level]. #cells values.
std::vector<int> TargetLevels(const RefinementField& field,
                              const grid::Grid& grid);

/// --dump-field: VTK legacy ASCII polydata. POINTS = source points, then
/// thickness samples, then 8 corners per written cell; VERTICES = the source
/// points and the samples; POLYGONS = the 6 faces of each written cell. Written
/// cells: every cell when the grid has at most 20000, else only those whose
/// target level exceeds their level; none without a grid. Cell data (one FIELD
/// block): "kind" (0 source point, 1 thickness sample, 2 cell face),
/// "thickness" (sample value, -1 elsewhere / when infinite), "target_level"
/// (TargetLevels, on cell faces; -1 elsewhere), "level" (cell level).
std::string FieldVtk(const RefinementField& field, const grid::Grid* grid);

}  // namespace hex::field
