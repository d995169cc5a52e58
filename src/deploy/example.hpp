// A synthetic camera frame written as the files `hograspflow infer` reads (the bundled
// examples/ frame is made this way; so are the tests' frames):
//   rgb.png, depth.png (16-bit, mm), intrinsics.json, hands.json (WiLoR's convention: the
//   sample's estimated hand, Sample::estimate, which is the true hand in a dataset without hand
//   noise, with `depth_error` metres more along the ray through the hand centre, as WiLoR's
//   monocular depth errs), extrinsics.json (a camera 0.7 m above a robot base, looking down),
//   ground_truth.json (the true T_cam_wrist and the labelled grasps in the camera frame).
// left: the frame is mirrored (u -> W - u): the hand becomes a left hand, reported as WiLoR does
// (right-hand MANO parameters, cam_t of the mirrored camera's x negated).
#pragma once

#include <string>

#include "data/sample.hpp"
#include "data/synth.hpp"

namespace hgf::deploy {

void write_example(const std::string& dir, const data::Sample& s, const data::FullFrame& f,
                   double depth_error, bool left);

}  // namespace hgf::deploy
