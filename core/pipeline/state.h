// Internal: what the pipeline object keeps between stages. Only pipeline.cpp and
// report.cpp include this.
#pragma once

#include <array>
#include <memory>
#include <string>
#include <vector>

#include "core/features/features.h"
#include "core/field/field.h"
#include "core/geometry/bvh.h"
#include "core/grid/grid.h"
#include "core/match/match.h"
#include "core/mesh/node_constraints.h"
#include "core/pipeline/pipeline.h"
#include "core/quality/hex_quality.h"
#include "core/smooth/smooth.h"

namespace hex::pipeline {

struct GridInfo {
  int level = 0;                 ///< finest level of the leaves
  double coarse_size = 0;        ///< level-0 cell edge
  double cell_size = 0;          ///< leaf edge
  std::array<int32_t, 3> dims{}; ///< level-0 cells per axis
  std::size_t cells = 0;
  double marked_ratio = 0;       ///< refinement field's marked / all at the chosen level
  std::size_t thickness_marked = 0;  ///< cells the thickness rule still marks there
  bool uniform = true;
  std::size_t leaves = 0;                    ///< leaves of the closed tree
  std::vector<std::size_t> leaves_per_level;
  std::array<std::size_t, 5> leaves_per_template{};    ///< mesh::TemplateKind order
  std::array<std::size_t, 5> elements_per_template{};
  std::size_t rounds = 0;                    ///< refinement rounds (mark -> refine -> balance)
  std::size_t upfront_refined = 0;
  std::size_t closure_passes = 0, closure_refined = 0, closure_marks = 0;
};

/// The issues' fit targets (final stage), by the quality stage's estimates (EstimateFit).
inline constexpr double kFitGapTarget = 0.005;     ///< of the bounding-box diagonal
inline constexpr double kFitVolumeTarget = 0.01;   ///< relative volume error
inline constexpr double kFitCurveTarget = 0.95;    ///< share of the CL length on mesh edges

/// A fit as EstimateFit sees it.
struct FitEstimate {
  double gap = 0;     ///< largest boundary gap to the STL / the diagonal
  double volume = 0;  ///< mesh volume / solid volume - 1
  double curves = 1;  ///< share of the CL length near boundary edges (1 without curves)
  bool meets = false; ///< all three within the targets
};

/// The final stage's floor raise (MeshOptions::fit_floor_raise).
struct FloorRaise {
  double floor = 0;     ///< the floor of the mesh kept
  bool tried = false;   ///< the stage ran again at the higher floor
  bool kept = false;    ///< ... and that mesh was kept
  FitEstimate at_raise; ///< of the mesh at the higher floor (when tried and valid)
};

struct CoreInfo {
  std::size_t inside_cells = 0;
  std::size_t removed_for_margin = 0;
  std::size_t removed_for_manifold = 0;
  std::size_t removed_for_visibility = 0;  ///< CoreOptions::visible_normals (matching follows)
  std::size_t pieces = 0;        ///< face-connected components of the core mesh
  std::size_t bodies = 0;        ///< bodies of the input surface (mesh::BodyCount)
  double volume_fraction = 0;    ///< core hex volume / the solid's volume
  /// Before matching: the margin used, and each margin tried with the folded buffer hexes
  /// its matching left (MeshOptions::margin_search; one entry without the search).
  double margin = 0;
  std::vector<std::pair<double, std::size_t>> margins_tried;
  std::vector<std::size_t> margin_pieces;  ///< core pieces at each of margins_tried
  std::vector<double> margin_match_seconds;  ///< time of the matching at each of margins_tried
};

struct Pipeline::State {
  MeshOptions options;
  std::string name;
  std::vector<uint8_t> bytes;
  bool loaded = false;
  std::array<bool, kStageCount> done{};
  Status status = Status::kOk;
  std::string message;

  Surface surface;
  SurfaceStats stats;
  std::unique_ptr<geometry::Bvh> bvh;
  features::Features features;
  FeatureView feature_view;
  field::RefinementField field;
  GridInfo grid_info;
  grid::Grid grid;
  CoreInfo core_info;
  /// The margin search's matching of the core it kept (MeshOptions::margin_search), for the
  /// matched stage to take instead of matching the same core again; empty otherwise.
  std::unique_ptr<match::MatchResult> searched_match;
  match::MatchStats match_stats;             ///< the matched stage's counts (report `matching`)
  /// Seconds of the matching that made the matched mesh: in the margin search (part of the
  /// core stage's time, the matched stage then reuses its result) or in the matched stage.
  double match_seconds = 0;
  mesh::NodeConstraints matched_constraints; ///< per node of meshes[kMatched], for the final stage
  /// The quality stage's constraints (released curve nodes become surface nodes) and counts.
  mesh::NodeConstraints final_constraints;
  smooth::ImproveStats final_stats;
  FloorRaise floor_raise;
  FitEstimate final_fit;  ///< of the final mesh (EstimateFit)
  std::array<HexMesh, kStageCount> meshes;
  std::array<std::vector<uint32_t>, kStageCount> boundary;  ///< BoundaryQuadsOf cache
  std::array<bool, kStageCount> boundary_done{};
  std::array<quality::QualitySummary, kStageCount> quality;
  std::array<double, kStageCount> seconds{};
  std::array<std::vector<Warning>, kStageCount> warnings;  ///< per stage
  std::vector<StageTiming> timings;                        ///< of the current results
  std::vector<Warning> all_warnings;                       ///< flattened, stage order
};

/// The report JSON of the current state (README documents the fields).
std::string ReportJson(const Pipeline::State& s);
/** The stage whose mesh a run up to `upto` hands out: the last one up to it that is done
 *  and has hexes (a stage this build or these options skip, or a withdrawn fitted mesh,
 *  falls back to the one before); -1 when there is none. */
int OutputStage(const Pipeline::State& s, Stage upto);

}  // namespace hex::pipeline
