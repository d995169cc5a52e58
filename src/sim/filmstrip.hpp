// A filmstrip of simulated trials drawn with the project's rasteriser: one row per trial, one
// panel per recorded moment (start, closed, settled, lifting, lifted, shaking, shaken, end or
// lost), object in grey-blue, palm dark grey, fingers orange, each panel centred on the TCP and
// seen along the gripper's y axis at its start pose (closing axis horizontal, approach down), so
// slip shows as the object moving between the fingers.
#pragma once

#include <string>
#include <vector>

#include "labels/gripper.hpp"
#include "labels/mesh.hpp"
#include "sim/simulator.hpp"

namespace hgf::sim {

struct FilmstripRow {
  std::string label;   // e.g. "grasp 3"
  TrialResult result;  // recorded (frames non-empty)
};

// Writes a PNG atomically; rows without frames are drawn as their label only.
void write_filmstrip(const std::string& path, const labels::Gripper& gripper,
                     const labels::TriMesh& object, const std::vector<FilmstripRow>& rows,
                     int panel = 180);

}  // namespace hgf::sim
