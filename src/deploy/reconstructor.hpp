// An optional TorchScript hand reconstructor (e.g. WiLoR exported as in tools/export_wilor.md)
// that turns detector boxes into the hands JSON's MANO parameters and camera translation.
//
// I/O signature of the module (checked on load and on every call; errors name the file, the
// output key and the expected shape):
//   attribute  image_size: int                    the square crop side S it expects
//   forward(x: Tensor[N, 3, S, S]) -> Dict[str, Tensor]
//     x: float32 RGB crops, ImageNet-normalised ((v / 255 - mean) / std), left hands mirrored
//        horizontally (WiLoR's convention: the network only sees right hands)
//     "global_orient": [N, 1, 3, 3] or [N, 3, 3]  rotation matrices (right-hand MANO)
//     "hand_pose":     [N, 15, 3, 3]              rotation matrices, MANO joint order
//     "betas":         [N, 10]
//     "pred_cam":      [N, 3]                     weak perspective (s, tx, ty) of the crop
// The crop is WiLoR's (render::wilor_crop, rescale 2). The full-image translation follows
// WiLoR's cam_crop_to_full with the REAL intrinsics instead of its assumed focal length
// (5000 / 256 · max(W, H)) and image-centre principal point, with b the crop side:
//   t_z = 2 f_x / (s b),  t_x = 2 (c_x,box − c_x) / (s b) ± t_x,crop,  t_y = 2 (c_y,box − c_y) / (s
//   b) + t_y,crop
// where ± is − for left hands (WiLoR flips t_x of a mirrored crop). The result is validated
// like a hands JSON entry (deploy/inputs.hpp).
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "deploy/inputs.hpp"
#include "render/camera.hpp"
#include "render/raster.hpp"

namespace hgf::deploy {

class Reconstructor {
 public:
  // Loads the module; a missing, corrupt or non-conforming file is an hgf::Error naming it.
  explicit Reconstructor(const std::string& path);
  ~Reconstructor();
  Reconstructor(Reconstructor&&) noexcept;
  Reconstructor& operator=(Reconstructor&&) noexcept;

  int image_size() const;
  // Boxes (is_right, box, score) in, complete detections out.
  std::vector<HandDetection> reconstruct(const render::Image& rgb, const render::Intrinsics& K,
                                         const std::vector<HandDetection>& boxes,
                                         double crop_rescale = 2.0) const;

 private:
  struct State;
  std::unique_ptr<State> s_;
};

}  // namespace hgf::deploy
