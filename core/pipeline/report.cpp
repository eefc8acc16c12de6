// The --report JSON. Field list and meaning: README.md, section "Report".
#include <string>

#include "core/pipeline/state.h"
#include "core/smooth/worst_elements.h"
#include "core/util/json.h"

namespace hex::pipeline {
namespace {

using util::JsonWriter;

void WriteVec(JsonWriter& w, const std::array<double, 3>& v) {
  w.BeginArray();
  for (double x : v) w.Number(x);
  w.EndArray();
}

void WriteInput(JsonWriter& w, const Pipeline::State& s) {
  const SurfaceStats& st = s.stats;
  w.Key("input").BeginObject();
  w.Key("name").String(s.name);
  w.Key("format").String(st.ascii ? "ascii" : "binary");
  w.Key("bytes").Int(static_cast<long long>(s.bytes.size()));
  w.Key("input_triangles").Int(st.input_triangles);
  w.Key("triangles").Int(st.triangles);
  w.Key("vertices").Int(st.vertices);
  w.Key("open_edges").Int(st.open_edges);
  w.Key("nonmanifold_edges").Int(st.nonmanifold_edges);
  w.Key("shells").Int(st.shells);
  w.Key("degenerate_removed").Int(st.degenerate_removed);
  w.Key("duplicates_removed").Int(st.duplicates_removed);
  w.Key("flipped").Int(st.flipped);
  w.Key("volume").Number(st.volume);
  w.Key("bbox").BeginObject();
  w.Key("min");
  WriteVec(w, st.bbox.min);
  w.Key("max");
  WriteVec(w, st.bbox.max);
  w.EndObject();
  w.EndObject();
}

void WriteQualityObject(JsonWriter& w, const quality::QualitySummary& q) {
  w.BeginObject();
  w.Key("min_scaled_jacobian").Number(q.min_scaled_jacobian);
  w.Key("mean_scaled_jacobian").Number(q.mean_scaled_jacobian);
  w.Key("inverted").Int(q.inverted);
  w.Key("condition_in_1_2_fraction").Number(q.condition_in_1_2_fraction);
  w.Key("max_condition").Number(q.max_condition);
  w.Key("sj_histogram").BeginArray();
  for (std::size_t c : q.sj_histogram) w.Int(static_cast<long long>(c));
  w.EndArray();
  w.EndObject();
}

void WriteQuality(JsonWriter& w, const quality::QualitySummary& q) {
  w.Key("quality");
  WriteQualityObject(w, q);
}

/** stage_quality: the quality summary of every stage with a hex mesh, so matched and final
 * can be compared. */
void WriteStageQuality(JsonWriter& w, const Pipeline::State& s) {
  w.Key("stage_quality").BeginObject();
  for (int i = 0; i < kStageCount; ++i) {
    if (!s.done[i] || s.meshes[i].HexCount() == 0) continue;
    w.Key(StageName(static_cast<Stage>(i)));
    WriteQualityObject(w, s.quality[i]);
  }
  w.EndObject();
}

/** worst_elements: the 10 lowest scaled Jacobians of the output mesh, where they are. */
void WriteWorstElements(JsonWriter& w, const Pipeline::State& s, int stage) {
  const mesh::NodeConstraints* c = nullptr;
  if (stage == static_cast<int>(Stage::kFinal)) c = &s.final_constraints;
  if (stage == static_cast<int>(Stage::kMatched)) c = &s.matched_constraints;
  w.Key("worst_elements").BeginArray();
  for (const smooth::WorstElement& e : smooth::WorstElements(s.meshes[stage], c, 10)) {
    w.BeginObject();
    w.Key("id").Int(e.id);
    w.Key("scaled_jacobian").Number(e.scaled_jacobian);
    w.Key("condition").Number(e.condition);
    w.Key("where").String(e.where);
    w.EndObject();
  }
  w.EndArray();
}

/** final: what the quality stage did. */
void WriteFinalInfo(JsonWriter& w, const Pipeline::State& s) {
  if (!s.done[static_cast<int>(Stage::kFinal)]) return;
  const smooth::ImproveStats& f = s.final_stats;
  w.Key("final").BeginObject();
  w.Key("inverted_before").Int(f.inverted_before);
  w.Key("inverted_after").Int(f.inverted_after);
  w.Key("min_scaled_jacobian_before").Number(f.min_sj_before);
  w.Key("min_scaled_jacobian_after").Number(f.min_sj_after);
  w.Key("sweeps").Int(f.sweeps);
  w.Key("moves").Int(f.moves);
  w.Key("untangle_moves").Int(f.untangle_moves);
  w.Key("laplacian_moves").Int(f.laplacian_moves);
  w.Key("optimisation_moves").Int(f.optimisation_moves);
  w.Key("nodes_moved").Int(f.nodes_moved);
  w.Key("projected_nodes").Int(f.projected_nodes);
  w.Key("released_curves").Int(f.released_curves);
  w.Key("released_nodes").Int(f.released_nodes);
  w.Key("wrap_hexes").Int(f.wrap_hexes);
  w.Key("three_on_curve_hexes").Int(f.three_on_curve_hexes);
  w.Key("topology_ops").Int(f.topology_ops);
  w.Key("curve_pillow_hexes").Int(f.curve_pillow_hexes);
  w.Key("pillow_hexes").Int(f.pillow_hexes);
  w.Key("fit_retracted").Int(f.fit_retracted);
  w.Key("fit_moves").Int(f.fit_moves);
  w.Key("fit_room_moves").Int(f.fit_room_moves);
  w.Key("fit_slides").Int(f.fit_slides);
  w.Key("off_target_nodes").Int(f.off_target_nodes);
  w.Key("curve_nodes").Int(f.curve_nodes);
  w.Key("off_target_curve_nodes").Int(f.off_target_curve_nodes);
  w.Key("far_curve_nodes").Int(f.far_curve_nodes);
  w.Key("max_off_target").Number(f.max_off_target);
  w.Key("max_off_target_rel").Number(f.max_off_target_rel);
  w.Key("curve_length").Number(f.curve_length);
  w.Key("captured_curve_length").Number(f.captured_curve_length);
  w.Key("fit_first").Bool(f.fit_first);
  w.Key("coincident_before").Int(f.coincident_before);
  w.Key("coincident_after").Int(f.coincident_after);
  w.Key("contacts_before").Int(f.contacts_before);
  w.Key("contacts_after").Int(f.contacts_after);
  w.Key("contacts_exact").Int(f.contacts_exact);
  w.Key("contact_guard").Bool(f.contact_guard);
  const FloorRaise& fr = s.floor_raise;
  auto fit = [&w](const char* key, const FitEstimate& e) {
    w.Key(key).BeginObject();
    w.Key("gap").Number(e.gap);
    w.Key("volume").Number(e.volume);
    w.Key("curves").Number(e.curves);
    w.Key("meets").Bool(e.meets);
    w.EndObject();
  };
  fit("fit", s.final_fit);
  w.Key("fit_floor").Number(fr.floor);
  w.Key("floor_raise").BeginObject();
  w.Key("tried").Bool(fr.tried);
  w.Key("kept").Bool(fr.kept);
  if (fr.tried) fit("at_raise", fr.at_raise);
  w.EndObject();
  w.Key("elastic").BeginObject();
  w.Key("kept").Bool(f.elastic_kept);
  w.Key("region_hexes").Int(f.elastic_region_hexes);
  w.Key("iterations").Int(f.elastic_iterations);
  w.Key("folds_before").Int(f.elastic_folds_before);
  w.Key("folds_after").Int(f.elastic_folds_after);
  w.Key("components").Int(f.elastic_components);
  w.Key("components_undone").Int(f.elastic_components_undone);
  w.Key("pending").Int(f.elastic_pending);
  w.EndObject();
  w.EndObject();
}

void WriteMesh(JsonWriter& w, const HexMesh& m) {
  w.Key("mesh").BeginObject();
  w.Key("nodes").Int(m.NodeCount());
  w.Key("hexes").Int(m.HexCount());
  std::vector<long long> per_level;
  for (uint8_t l : m.level) {
    if (l >= per_level.size()) per_level.resize(l + 1, 0);
    ++per_level[l];
  }
  w.Key("hexes_per_level").BeginArray();
  for (long long c : per_level) w.Int(c);
  w.EndArray();
  w.EndObject();
}

void WriteStageInfo(JsonWriter& w, const Pipeline::State& s) {
  if (s.done[static_cast<int>(Stage::kFeatures)]) {
    const FeatureView& f = s.feature_view;
    w.Key("features").BeginObject();
    w.Key("surfaces").Int(f.surfaces);
    w.Key("curves").Int(f.curve_offsets.empty() ? 0 : f.curve_offsets.size() - 1);
    w.Key("corners").Int(f.corners.size() / 3);
    w.Key("feature_edges").Int(f.feature_edges);
    w.EndObject();
  }
  if (s.done[static_cast<int>(Stage::kGrid)]) {
    const GridInfo& g = s.grid_info;
    w.Key("grid").BeginObject();
    w.Key("kind").String(g.uniform ? "uniform" : "adaptive");
    w.Key("level").Int(g.level);
    w.Key("coarse_size").Number(g.coarse_size);
    w.Key("cell_size").Number(g.cell_size);
    w.Key("coarse_dims").BeginArray();
    for (int32_t d : g.dims) w.Int(d);
    w.EndArray();
    w.Key("cells").Int(g.cells);
    w.Key("leaves").Int(g.leaves);
    w.Key("leaves_per_level").BeginArray();
    for (std::size_t n : g.leaves_per_level) w.Int(n);
    w.EndArray();
    static const char* const kTemplates[] = {"zero", "node", "edge", "face", "all"};
    w.Key("leaves_per_template").BeginObject();
    for (int k = 0; k < 4; ++k) w.Key(kTemplates[k]).Int(g.leaves_per_template[k]);
    w.EndObject();
    w.Key("elements_per_template").BeginObject();
    for (int k = 0; k < 4; ++k) w.Key(kTemplates[k]).Int(g.elements_per_template[k]);
    w.EndObject();
    w.Key("rounds").Int(g.rounds);
    w.Key("upfront_refined").Int(g.upfront_refined);
    w.Key("marked_ratio").Number(g.marked_ratio);
    w.Key("alpha").Number(s.options.alpha);
    w.Key("thickness_marked").Int(g.thickness_marked);
    w.Key("closure_passes").Int(g.closure_passes);
    w.Key("closure_refined").Int(g.closure_refined);
    w.Key("closure_marks").Int(g.closure_marks);
    w.EndObject();
    const field::RefinementField& f = s.field;
    w.Key("field").BeginObject();
    w.Key("curvature_sources").Int(f.source_points.size() / 3);
    w.Key("thickness_samples").Int(f.sample_thickness.size());
    w.Key("thickness_min").Number(f.thickness_min);
    w.Key("thickness_estimate").Number(f.thickness_estimate);
    w.EndObject();
  }
  if (s.done[static_cast<int>(Stage::kCore)]) {
    w.Key("core").BeginObject();
    w.Key("inside_cells").Int(s.core_info.inside_cells);
    w.Key("removed_for_margin").Int(s.core_info.removed_for_margin);
    w.Key("removed_for_manifold").Int(s.core_info.removed_for_manifold);
    w.Key("removed_for_visibility").Int(s.core_info.removed_for_visibility);
    w.Key("pieces").Int(s.core_info.pieces);
    w.Key("bodies").Int(s.core_info.bodies);
    w.Key("volume_fraction").Number(s.core_info.volume_fraction);
    w.Key("margin").Number(s.core_info.margin);
    w.Key("margins_tried").BeginArray();
    for (std::size_t i = 0; i < s.core_info.margins_tried.size(); ++i) {
      w.BeginObject();
      w.Key("margin").Number(s.core_info.margins_tried[i].first);
      w.Key("unrepaired_folds").Int(s.core_info.margins_tried[i].second);
      if (i < s.core_info.margin_pieces.size()) w.Key("pieces").Int(s.core_info.margin_pieces[i]);
      if (i < s.core_info.margin_match_seconds.size())
        w.Key("match_seconds").Number(s.core_info.margin_match_seconds[i]);
      w.EndObject();
    }
    w.EndArray();
    w.EndObject();
  }
}

/** The matched stage's counts (README, "Report"). */
void WriteMatching(JsonWriter& w, const Pipeline::State& s) {
  if (!s.done[static_cast<int>(Stage::kMatched)]) return;
  const match::MatchStats& m = s.match_stats;
  w.Key("matching").BeginObject();
  w.Key("seconds").Number(s.match_seconds);
  w.Key("boundary_nodes").Int(m.boundary_nodes);
  w.Key("buffer_hexes").Int(m.boundary_quads);
  w.Key("nodes_projected").Int(m.nodes_projected);
  w.Key("by_ray").Int(m.by_ray);
  w.Key("by_closest").Int(m.by_closest);
  w.Key("unrestricted").Int(m.unrestricted);
  w.Key("cv_total").Int(m.cv_total);
  w.Key("cv_placed").Int(m.cv_placed);
  w.Key("curves").Int(m.curves);
  w.Key("cl_chains").Int(m.cl_chains);
  w.Key("curve_nodes").Int(m.curve_nodes);
  w.Key("three_on_quad").Int(m.three_on_quad);
  w.Key("folds_before_repair").Int(m.folds_before_repair);
  w.Key("unrepaired_folds").Int(m.unrepaired_folds);
  w.EndObject();
}

void WriteStages(JsonWriter& w, const Pipeline::State& s) {
  w.Key("stages").BeginArray();
  for (const StageTiming& t : s.timings) {
    w.BeginObject();
    w.Key("name").String(StageName(t.stage));
    w.Key("seconds").Number(t.seconds);
    w.EndObject();
  }
  w.EndArray();
  w.Key("stages_available").BeginObject();
  for (int i = 0; i < kStageCount; ++i)
    w.Key(StageName(static_cast<Stage>(i))).Bool(StageAvailable(static_cast<Stage>(i), s.options));
  w.EndObject();
}

void WriteOptions(JsonWriter& w, const Pipeline::State& s) {
  w.Key("options").Raw(OptionsJson(s.options));
  w.Key("unused_options").BeginArray();
  for (const OptionInfo& o : OptionTable()) {
    Stage st;
    if (ParseStage(o.used_by, &st) && !StageAvailable(st, s.options)) w.String(o.name);
  }
  w.EndArray();
}

}  // namespace

std::string ReportJson(const Pipeline::State& s) {
  JsonWriter w;
  w.BeginObject();
  w.Key("hexmesh_version").String("0.1.0");
  w.Key("status").String(StatusName(s.status));
  if (s.status != Status::kOk) w.Key("message").String(s.message);
  if (s.done[0]) WriteInput(w, s);
  WriteOptions(w, s);
  WriteStages(w, s);
  WriteStageInfo(w, s);
  WriteMatching(w, s);
  WriteFinalInfo(w, s);
  WriteStageQuality(w, s);
  const int last = OutputStage(s, Stage::kFinal);
  w.Key("output_stage");
  if (last >= 0) {
    w.String(StageName(static_cast<Stage>(last)));
    WriteMesh(w, s.meshes[last]);
    WriteQuality(w, s.quality[last]);
    WriteWorstElements(w, s, last);
  } else {
    w.Null();
  }
  w.Key("warnings").BeginArray();
  for (const Warning& x : s.all_warnings) {
    w.BeginObject().Key("code").String(x.code).Key("message").String(x.message).EndObject();
  }
  w.EndArray();
  w.EndObject();
  return w.str();
}

}  // namespace hex::pipeline
