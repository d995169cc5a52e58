// HOGraspNet -> dataset shards: walks the official folder layout, evaluates each frame's hand,
// places the scanned object, runs the paper's PJ labelling (antipodal grasps on the object mesh,
// kept by region-conditioned contact matching against the frame's contact map) and writes the
// same shard format as `synth`, so training cannot tell the two sources apart.
#pragma once

#include <string>
#include <vector>

#include "data/hand_noise.hpp"
#include "hand/hand_model.hpp"
#include "labels/antipodal.hpp"
#include "labels/gripper.hpp"

namespace hgf::data {

// Which images a frame is read from. The official loader's preference (`Auto`): the cropped
// release (source_augmented/[seq]/trial_[k]/rgb_crop, depth_crop) when that trial's folder
// exists, else the full frames (source_data/[seq]/trial_[k]/rgb, depth). `Aug` reads the
// background-augmented crops (rgb_aug) with depth_crop.
enum class ImageSource { Auto, Full, Crop, Aug };
ImageSource parse_image_source(const std::string& name);  // "auto" | "full" | "crop" | "aug"
const char* image_source_name(ImageSource s);

// One annotated frame found in the layout (image paths may not exist: the labeller checks).
struct HOGraspNetFrameRef {
  std::string sequence;  // "[date]_S[subject]_obj_[obj]_grasp_[grasp]"
  int trial = 0;
  std::string camera;                      // mas, sub1, sub2, sub3
  std::string frame;                       // "[cam]_[frame]" file stem
  ImageSource images = ImageSource::Full;  // resolved: Full, Crop or Aug
  std::string json, rgb, depth, hand_mask, obj_mask;
};

// The sequence folders under ROOT/labeling_data/, sorted (other names are skipped).
std::vector<std::string> hograspnet_sequences(const std::string& root);

// The official layout, data kind first (the dataset's docs/data_structure.md):
//   ROOT/labeling_data/[seq]/trial_[k]/annotation/[cam]/[cam]_[frame].json
//   ROOT/source_data/[seq]/trial_[k]/{rgb,depth}/[cam]/[cam]_[frame].{jpg,png}      (1920x1080)
//   ROOT/source_augmented/[seq]/trial_[k]/{rgb_crop,rgb_aug,depth_crop}/[cam]/…     (640x480)
//   ROOT/extra_data/[seq]/trial_[k]/{hand_mask,obj_mask}/[cam]/[cam]_[frame].png
//   ROOT/obj_scanned_models/[id]_[name]/[id]_[name].obj
// Every annotation JSON, sorted. Like the official loader it requires labeling_data/ and at least
// one image source (the one `images` asks for); a missing kind is an error naming the folder.
std::vector<HOGraspNetFrameRef> walk_hograspnet(const std::string& root,
                                                ImageSource images = ImageSource::Auto);

struct HOGraspNetLabelOptions {
  int split_setup = 0;  // official setup s0..s4
  ImageSource images = ImageSource::Auto;
  int crop_size = 224;
  double crop_rescale = 2.0;
  double contact_threshold = 0.5;  // a vertex is in contact when its contact value exceeds this
  double match_radius = 0.015;
  int min_grasps = 1;  // frames with fewer accepted grasps are skipped (and counted)
  int max_grasps = 64;
  double length_unit_m = 1e-3;  // unit of extrinsic and object_mat translations (mm)
  double mesh_unit_m = 1e-3;    // unit of the scanned OBJ files (mm)
  double depth_unit_m = 1e-3;   // 16-bit depth PNG counts (mm)
  int shard_size = 256;
  // The hand the networks read (Sample::estimate): the annotated hand under this noise model
  // (data/hand_noise.hpp), drawn per written sample from `noise_seed`; the annotation stays the
  // truth of labels and contacts.
  HandNoise hand_noise;
  uint64_t noise_seed = 0;
  labels::Gripper gripper = labels::default_gripper();
  labels::AntipodalOptions antipodal;
  // One rank of a parallel run (data/rank_parts.hpp): frames are labelled in blocks of
  // shard_size, block b written as shard b, and rank r takes the blocks b ≡ r (mod world).
  int rank = 0, world = 1;
};

struct HOGraspNetLabelReport {
  int64_t frames = 0, written = 0, skipped_left = 0, skipped_few_grasps = 0;
  int64_t train = 0, val = 0, test = 0;         // written samples per split
  int64_t full_images = 0, cropped_images = 0;  // written samples per image source
  std::vector<std::string> shards;
  // Whether this call completed the dataset (always alone; in a parallel run, when this rank
  // was the last to finish, and then the counts are those of every rank).
  bool manifest_written = false;
};

// Right-hand frames are labelled with `model` (a right MANO model). Left-hand frames are counted
// and skipped: mirroring needs the left model's own vertices.
HOGraspNetLabelReport label_hograspnet(const std::string& root, const hand::HandModel& model,
                                       const std::string& out_dir,
                                       const HOGraspNetLabelOptions& opts);

}  // namespace hgf::data
