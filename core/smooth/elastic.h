// Global foldover-free untangling of a hex mesh region: minimises a barrier energy of the
// hexes' corner Jacobians over every movable node at once, so that a fold a node-by-node
// untangler cannot undo (the neighbours must move together) opens. Garanzha, Kaporin,
// Kudryavtseva, Protais, Ray, Sokolov, "Foldover-free maps in 50 lines of code" (2021), as
// PROT-C implements it (../shared/reference/matching-and-quality.md section 3, "Global
// elliptic"):
//  - per hex corner, J = [e1 e2 e3] / s (the corner's three edges, s the hex's mean edge
//    length in the input), D = det J, and
//      f(J) = (1 - theta) (|J|_F^2 / 3)^(3/2) / chi(D) + theta (D^2 + 1) / chi(D),
//    chi(D) = (D + sqrt(eps^2 + D^2)) / 2, a smooth positive stand-in for D that tends to it
//    as eps -> 0. The first term is scale-invariant and >= 1 for a positive J, = 1 only for a
//    similarity of the cube's corner; the second keeps the volume near s^3. (PROT-C raises
//    the first to the power 1, over chi^(2/3); the 3/2 form here needs only sqrt, so the
//    same bits come out in WebAssembly as natively.)
//  - eps follows PROT-C's schedule: sigma = max(1 - E / E_prev, sigma_floor) (PROT-C: 0.1),
//    mu = (1 - sigma) chi(eps, D_min), eps = 2 sqrt(mu (mu - D_min)) while D_min < mu, else
//    1e-10 (the barrier proper); each eps step is an L-BFGS minimisation.
//  - anchored nodes (boundary nodes: plane, line or point) add w (dist / s_v)^2, with the
//    tangential part of the plane and line anchors weighted by `slide` (they may slide).
// Deterministic: fixed order, only IEEE + - * / sqrt.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <vector>

namespace hex::smooth {

/** Where an anchored node is held (softly). */
struct Anchor {
  enum Kind : uint8_t { kNone = 0, kPlane = 1, kLine = 2, kPoint = 3 };
  uint8_t kind = kNone;
  std::array<double, 3> p{};  ///< a point of the plane / line, or the point
  std::array<double, 3> d{};  ///< plane: unit normal; line: unit direction
};

struct ElasticOptions {
  int outer = 100;           ///< eps steps at most
  int inner = 15;            ///< L-BFGS iterations per eps step at most
  /// Smallest share by which an eps step lowers chi(eps, D_min) (PROT-C: 0.1). 0.3 here:
  /// on u_block 26 steps of 15 iterations untangle what took 63 of up to 100 at 0.1.
  double sigma_floor = 0.3;
  double theta = 1e-3;       ///< volume term's weight
  double anchor_weight = 10;   ///< w of the anchor penalty (per node, against ~1 per corner)
  double slide = 0.1;        ///< weight of the tangential part of plane and line anchors
};

struct ElasticResult {
  std::vector<double> positions;  ///< #3N, the input's where not movable
  double min_det_before = 0, min_det_after = 0;  ///< smallest normalised corner det of the region's hexes
  std::size_t inverted_before = 0, inverted_after = 0;  ///< their corners with det <= 0
  std::size_t region_hexes = 0, region_nodes = 0;
  int outer = 0, iterations = 0;  ///< eps steps and L-BFGS iterations run
};

/// Untangles the hexes (#8H, VTK order) that have a node marked in `movable` (#N), moving
/// only those nodes; `anchors` is #N (or empty: none). Hexes with a repeated node are left
/// out. Positions #3N.
ElasticResult UntangleElastic(const std::vector<double>& positions, const std::vector<uint32_t>& hexes,
                              const std::vector<uint8_t>& movable, const std::vector<Anchor>& anchors,
                              const ElasticOptions& o);

}  // namespace hex::smooth
