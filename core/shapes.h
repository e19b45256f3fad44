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

/// A closed jar that shows what the enhancement recovers (the demo's object): a body of
/// revolution about y (the turntable's axis; 2 high, 1.8 across at its belly, a neck below its
/// top; radius VaseRadius(y)) with "MERGE 2-3D" engraved twice round its belly (0.025 deep with
/// sloping walls, letters 0.45 high, each copy on a third of the circumference), a knurled band at
/// its shoulder (diamonds 0.010 high), flutes down its foot (0.015) and rings round its neck
/// (0.010), on the sphere mesh of `levels`
/// so that the coarse mesh (the truth smoothed) keeps its faces. The relief is what smoothing
/// removes and the normal maps show.
Mesh MakeVase(int levels);
/// The vase's radius at height `h` in [-1, 1] before its relief.
double VaseRadius(double h);

}  // namespace m23
