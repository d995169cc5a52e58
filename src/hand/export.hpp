// Posed hands in and out for other tools: a hand pose named or read from a JSON file (the
// `hand --pose` input), OBJ (vertices, faces) and binary-free ASCII PLY with a per-vertex
// `region` property, plus a picture of a few poses drawn by render/.
#pragma once

#include <ATen/core/Tensor.h>

#include <string>
#include <vector>

#include "hand/hand_model.hpp"

namespace hgf::hand {

// A pose name (flat, fist, pinch: ProceduralHand::named_pose) or a JSON file {"pose": [45],
// "shape": [10], "global_orient": [3], "transl": [3]} (all but "pose" optional; radians, metres;
// unknown fields and non-finite numbers are errors naming the file and field). Batch of one.
HandInput read_hand_input(const std::string& spec);

// vertices [Nv, 3] metres, faces [F, 3]; regions [Nv] (PLY only, may be undefined). The format
// follows the extension (.obj or .ply); anything else is an error. Written atomically.
void write_mesh(const std::string& path, const at::Tensor& vertices, const at::Tensor& faces,
                const at::Tensor& regions = {});

// Renders the model in the given poses ([45] each), a column per pose, rows: palm view and
// side view, faces coloured by region. Written atomically as PNG.
void render_poses(const std::string& path, const HandModel& model,
                  const std::vector<at::Tensor>& poses, int cell = 320);

}  // namespace hgf::hand
