// One POST /v1/infer request, from its multipart form to the frame and options of
// deploy/infer.hpp. The form carries the same inputs as `hograspflow infer`, one part each:
//   rgb         PNG or JPEG (required)
//   depth       16-bit PNG (options.depth_unit metres per count, default 1e-3) or float .npy in
//               metres (optional)
//   intrinsics  JSON {fx, fy, cx, cy, width, height} (required)
//   hands       WiLoR-convention hands JSON, or
//   boxes       hand boxes JSON, for a server started with a reconstructor
//   extrinsics  JSON {T_base_cam} (optional)
//   options     JSON of per-request options (optional; RequestOptionFields lists them)
// The parts are read by the very readers the CLI uses, so every check and limit is the same and
// so is every message: a part is stored under its field's file name (rgb.png, intrinsics.json,
// ...) in a private scratch folder, and messages name that file name, never the folder. A part
// the form does not define, a part given twice or an unknown option is an error.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "deploy/infer.hpp"

namespace hgf::serve {

// One part of the form. `content` views the request body's bytes (no copy of an upload); it
// must outlive read_infer_request.
struct Part {
  std::string name, filename, content_type;
  std::string_view content;
};

struct InferRequest {
  deploy::Frame frame;           // frame.files names the parts ("rgb.png", "hands.json", ...)
  deploy::InferOptions options;  // the server's defaults overridden by the options part
};

// The form fields, in the order above, and the options part's fields.
const std::vector<std::string>& form_fields();
const std::vector<std::string>& option_fields();

// Reads `parts` into a frame through deploy::load_frame. `scratch` is an existing, private,
// empty folder that the caller removes afterwards; `reconstructor` says whether a boxes part can
// be completed. Throws hgf::Error naming the part (and field) at fault.
InferRequest read_infer_request(const std::vector<Part>& parts,
                                const deploy::InferOptions& defaults, bool reconstructor,
                                const std::string& scratch);

// `message` with every mention of the scratch folder removed, so that it names the parts as a
// CLI user's message names their files.
std::string without_folder(std::string message, const std::string& folder);

}  // namespace hgf::serve
