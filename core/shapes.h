// Procedural test objects for the synthetic scenes (merge23d simulate --scene ...).
#pragma once

#include "core/mesh.h"

namespace m23 {

/// Unit sphere from an icosahedron subdivided `levels` times (20 * 4^levels faces), projected
/// onto the sphere, with exact normals.
Mesh MakeSphere(int levels);

/// Axis-aligned cube of side 2 centred at the origin, each face a grid of `cells` x `cells`
/// squares (two triangles each), sharing vertices along the edges: sharp edges and corners.
Mesh MakeCube(int cells);

/// A closed shell with fine relief, like a carved scarab: an ellipsoid (semi-axes 1.3, 0.9,
/// 0.6) from a sphere subdivided `levels` times, displaced along its normal by grooves, ridges and
/// bumps whose amplitude is about 1% of its size and whose wavelengths are a few times the
/// smoothing width of the coarse-mesh protocol, so that smoothing removes them.
Mesh MakeBumpy(int levels);

}  // namespace m23
