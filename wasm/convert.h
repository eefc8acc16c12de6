// Conversions between the core's plain structs and JavaScript values, for the
// Embind bindings (wasm/bindings.cpp). Everything that leaves the heap is
// copied out once (typed_memory_view(...).slice()), so the JS side holds
// ordinary typed arrays that survive heap growth and can be transferred to
// another thread.
//
// This header is included by wasm/bindings.cpp only; it is Emscripten-specific.
#pragma once

#include <emscripten/val.h>

#include <cstdint>
#include <string>
#include <vector>

#include "core/pipeline/options.h"
#include "core/pipeline/pipeline.h"
#include "core/types.h"

namespace hex::wasm {

using emscripten::typed_memory_view;
using emscripten::val;

/// A fresh JS typed array holding a copy of `v` (Float64Array for double,
/// Uint32Array for uint32_t, Uint8Array for uint8_t, Float32Array for float).
/// Empty vector -> empty array of the right type.
template <typename T>
val CopyOut(const std::vector<T>& v) {
  return val(typed_memory_view(v.size(), v.data())).call<val>("slice");
}

/// Copy of a std::string's bytes as a Uint8Array (file contents for download).
inline val BytesOut(const std::string& s) {
  const auto* p = reinterpret_cast<const uint8_t*>(s.data());
  return val(typed_memory_view(s.size(), p)).call<val>("slice");
}

/// Copies a JS Uint8Array (or any array-like of bytes) into a std::string with
/// one TypedArray.set into a heap view (no per-element calls).
inline std::string BytesIn(const val& bytes) {
  std::string out(bytes["length"].as<std::size_t>(), '\0');
  if (!out.empty()) {
    auto* p = reinterpret_cast<uint8_t*>(out.data());
    val(typed_memory_view(out.size(), p)).call<void>("set", bytes);
  }
  return out;
}

/// {status: 'ok'|'invalid_stl'|..., message}: the result of every bound call.
inline val StatusOut(Status status, const std::string& message) {
  val r = val::object();
  r.set("status", std::string(StatusName(status)));
  r.set("message", message);
  return r;
}

/// [{code, message}, ...]
inline val WarningsOut(const std::vector<Warning>& warnings) {
  val arr = val::array();
  for (const Warning& w : warnings) {
    val o = val::object();
    o.set("code", w.code);
    o.set("message", w.message);
    arr.call<void>("push", o);
  }
  return arr;
}

/// [{stage: 'grid', seconds}, ...]
inline val TimingsOut(const std::vector<pipeline::StageTiming>& timings) {
  val arr = val::array();
  for (const pipeline::StageTiming& t : timings) {
    val o = val::object();
    o.set("stage", std::string(pipeline::StageName(t.stage)));
    o.set("seconds", t.seconds);
    arr.call<void>("push", o);
  }
  return arr;
}

/// {positions: Float64Array 3V, triangles: Uint32Array 3T}
inline val SurfaceOut(const Surface& s) {
  val o = val::object();
  o.set("positions", CopyOut(s.positions));
  o.set("triangles", CopyOut(s.triangles));
  return o;
}

/// {surfaces, featureEdges, surfaceId, curvePoints, curveOffsets, corners}
inline val FeaturesOut(const pipeline::FeatureView& f) {
  val o = val::object();
  o.set("surfaces", static_cast<double>(f.surfaces));
  o.set("featureEdges", static_cast<double>(f.feature_edges));
  o.set("surfaceId", CopyOut(f.surface_id));
  o.set("curvePoints", CopyOut(f.curve_points));
  o.set("curveOffsets", CopyOut(f.curve_offsets));
  o.set("corners", CopyOut(f.corners));
  return o;
}

/// MeshArrays: {positions 3N, hexes 8H (VTK order), boundaryQuads 4Q (outward),
/// level H, origin H, scaledJacobian H (empty when the stage computed no
/// quality), template H (3-refinement template of the grid leaf: 0 zero, 1 node,
/// 2 edge, 3 face; empty when unknown)}.
inline val MeshOut(const HexMesh& m,
                   const std::vector<uint32_t>& boundary_quads) {
  val o = val::object();
  o.set("positions", CopyOut(m.positions));
  o.set("hexes", CopyOut(m.hexes));
  o.set("boundaryQuads", CopyOut(boundary_quads));
  o.set("level", CopyOut(m.level));
  o.set("origin", CopyOut(m.origin));
  o.set("scaledJacobian", CopyOut(m.quality));
  o.set("template", CopyOut(m.templ));
  return o;
}

/// The option table as [{name, jsName, kind, help, usedBy, default}]; `default`
/// is the value in a default-constructed MeshOptions, read back through
/// OptionsJson so that the table and the struct cannot disagree.
inline val OptionTableOut() {
  val defaults = val::global("JSON").call<val>(
      "parse", pipeline::OptionsJson(pipeline::MeshOptions{}));
  val arr = val::array();
  for (const pipeline::OptionInfo& info : pipeline::OptionTable()) {
    val o = val::object();
    o.set("name", std::string(info.name));
    o.set("jsName", std::string(info.js_name));
    o.set("kind", std::string(info.kind));
    o.set("help", std::string(info.help));
    o.set("usedBy", std::string(info.used_by));
    o.set("default", defaults[std::string(info.name)]);
    double lo = 0, hi = 0;
    std::string range;  // the core's own range, so the web form refuses what SetOption does
    if (pipeline::OptionRange(info.name, &lo, &hi, &range)) {
      o.set("min", lo);
      o.set("max", hi);
      o.set("range", range);
    }
    arr.call<void>("push", o);
  }
  return arr;
}

}  // namespace hex::wasm
