// viewer.html: an interactive 3D view of one inferred frame, one self-contained file that opens
// from disk with no network (docs/deployment.md, "Viewer"). three.js (the pinned npm package
// scripts/setup installs) is inlined through an import map of data: URLs; the scene data sits in
// the page as JSON with base64 arrays. It shows, in the camera frame C drawn with +y up (OpenCV's
// y down and z forward flipped for the screen): the depth point cloud in RGB colour, each hand
// mesh coloured by predicted contact, its best grasps as gripper boxes coloured by score (the
// best outlined), the camera and base frames as axes, a side list of grasps (rank, score, width,
// width source, collisions) that highlights the clicked one, and the taxonomy top-5. The page
// publishes `window.viewerState` = {ready, hands, grasps, points, handVertices, selected,
// errors}, which the browser test reads.
#pragma once

#include <nlohmann/json.hpp>

#include <string>
#include <vector>

#include "deploy/infer.hpp"

namespace hgf::deploy {

// The JavaScript the page inlines: three.module.min.js and OrbitControls.js of the pinned three.
struct ViewerAssets {
  std::string three, orbit_controls;
  std::string version;  // of the three package
};

// Reads them from an installed three package folder (node_modules/three); a missing file is an
// hgf::Error that names the folder and the way out (scripts/setup installs it).
ViewerAssets load_viewer_assets(const std::string& three_dir);

// The page for `results` of `frame` (at most `draw` grasps per hand; `stride`: every stride-th
// depth pixel in the point cloud). `document` is the infer document the results were written
// to (its taxonomy and grasp list are shown as they are there).
std::string viewer_html(const nlohmann::json& document, const Frame& frame,
                        const std::vector<HandResult>& results, const labels::Gripper& gripper,
                        int draw, const ViewerAssets& assets, int stride = 2);

}  // namespace hgf::deploy
