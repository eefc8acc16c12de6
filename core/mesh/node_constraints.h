// Where each node of a boundary-matched hex mesh is allowed to move: the contract between
// the matching stage (core/match, which fills it) and the quality stage (which honours
// it). Indices refer to features::Features of the same surface.
#pragma once

#include <cstdint>
#include <vector>

namespace hex::mesh {

enum class NodeKind : uint8_t {
  kFree = 0,     ///< interior node: moves freely
  kSurface = 1,  ///< boundary node on SF patch `id` (features::Features::surface_id values)
  kCurve = 2,    ///< boundary node on feature curve `id` (index into curve_offsets)
  kCorner = 3,   ///< boundary node fixed on CV `id` (index into features::Features::corners)
};

/// One entry per mesh node (#N each). id is 0 for kFree nodes.
struct NodeConstraints {
  std::vector<uint8_t> kind;  ///< #N NodeKind
  std::vector<uint32_t> id;   ///< #N patch, curve or corner index (see NodeKind)
  std::size_t size() const { return kind.size(); }
};

}  // namespace hex::mesh
