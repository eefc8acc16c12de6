// Whole-mesh measures that say what a stage lost: how many face-connected pieces a hex mesh
// has, its volume, and how many bodies the input surface describes. Generic over any
// hex::HexMesh / hex::Surface (no grid structure assumed).
#pragma once

#include <cstddef>
#include <string>

#include "core/types.h"

namespace hex::mesh {

/// Number of face-connected components of `m`: two hexes are connected when they share a
/// face (all four nodes of one hex's face are nodes of the other; in a conforming mesh
/// that is the same face). Hexes that touch only along an edge or at a corner are separate
/// pieces. 0 for an empty mesh. Memory: about 40 bytes per hex plus 4 per node.
std::size_t ComponentCount(const HexMesh& m);

/// Sum of the hex volumes of `m`. Each hex is split into 24 tetrahedra through its face
/// centroids and its centroid, so the result is exact for hexes with planar faces (every
/// grid or core cell) and a close approximation for warped ones. Inverted hexes count
/// negative.
double HexVolume(const HexMesh& m);

/// Bodies of a repaired surface: edge-connected shells (Surface::shell) whose signed volume
/// is positive, i.e. oriented outward. RepairSurface orients cavities (closed shells inside
/// another) inward, so they have negative volume and are not counted; an open shell counts
/// when its volume about the origin is positive. At least 1 for a non-empty surface.
std::size_t BodyCount(const Surface& s);

/// What the core stage kept of the solid.
struct CoreStats {
  std::size_t pieces = 0;       ///< ComponentCount of the core mesh
  std::size_t bodies = 0;       ///< BodyCount of the input surface
  double volume_fraction = 0;   ///< HexVolume(core) / solid volume (0 when the volume is not > 0)
};

/// Measures a core mesh against the surface it came from; `solid_volume` is the repaired
/// surface's signed volume (SurfaceStats::volume).
CoreStats MeasureCore(const HexMesh& core, const Surface& surface, double solid_volume);

/// True when the core lost the shape: more pieces than the solid has bodies, or less than
/// kMinVolumeFraction of its volume.
bool Fragmented(const CoreStats& c);
inline constexpr double kMinVolumeFraction = 0.5;

/// The `core_fragmented` warning for a fragmented core: the figures, and what to change
/// (finer cells: --max-level, --size, --max-cells; for an open surface, closing its holes).
/// `open_edges` is SurfaceStats::open_edges.
Warning FragmentationWarning(const CoreStats& c, std::size_t open_edges);

/// The message that rejects an open surface whose core is fragmented: the generalised
/// winding number could not decide inside from outside through the holes.
std::string OpenSurfaceRejection(const CoreStats& c, std::size_t open_edges);

}  // namespace hex::mesh
