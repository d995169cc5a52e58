#include "data/hograspnet_label.hpp"

#include <ATen/ATen.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <functional>
#include <initializer_list>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <regex>

#include "core/error.hpp"
#include "core/fs.hpp"
#include "core/limits.hpp"
#include "core/names.hpp"
#include "core/progress.hpp"
#include "core/rng.hpp"
#include "data/hograspnet.hpp"
#include "data/rank_parts.hpp"
#include "data/shard.hpp"
#include "hand/mano.hpp"
#include "labels/raycast.hpp"
#include "render/image_io.hpp"

namespace hgf::data {

namespace sfs = std::filesystem;

namespace {
// Part of a resumed block's identity: bump it when the labelling of a frame changes, so shards
// of an older labeller are relabelled rather than kept.
constexpr int kLabellerVersion = 1;

constexpr NameTable<ImageSource, 4> kImageSources = {{{"auto", ImageSource::Auto},
                                                      {"full", ImageSource::Full},
                                                      {"crop", ImageSource::Crop},
                                                      {"aug", ImageSource::Aug}}};
}  // namespace

ImageSource parse_image_source(const std::string& name) {
  return parse_name(name, kImageSources, "--images", "image source");
}

const char* image_source_name(ImageSource s) {
  return name_of(s, kImageSources);
}

namespace {

// The pre-release layout put the sequence first ([seq]/trial_[k]/labeling_data/…); say so
// instead of "not found" when a user points us at such a tree.
bool looks_sequence_first(const sfs::path& root) {
  std::error_code ec;
  for (const auto& e : sfs::directory_iterator(root, ec)) {
    if (!e.is_directory()) continue;
    if (is_sequence_name(e.path().filename().string())) return true;
  }
  return false;
}

}  // namespace

std::vector<std::string> hograspnet_sequences(const std::string& root) {
  check(sfs::is_directory(root), root, "HOGraspNet data folder does not exist");
  const sfs::path ann = sfs::path(root) / "labeling_data";
  if (!sfs::is_directory(ann)) {
    std::string what =
        "expected folder " + ann.string() +
        " (annotations: labeling_data/[seq]/trial_[k]/annotation/[cam]/[cam]_[frame].json)";
    if (looks_sequence_first(root))
      what +=
          "; this tree puts the sequence first ([seq]/trial_[k]/labeling_data/…), but the "
          "dataset ships with the data kind first (docs/dataset.md)";
    throw Error(root + ": " + what);
  }
  std::vector<std::string> out;
  for (const auto& seq : sfs::directory_iterator(ann)) {
    if (!seq.is_directory()) continue;
    const std::string name = seq.path().filename().string();
    if (!is_sequence_name(name)) continue;  // not a sequence folder
    parse_sequence_name(name);              // one with numbers too long is an error, not skipped
    out.push_back(name);
  }
  std::sort(out.begin(), out.end());
  return out;
}

std::vector<HOGraspNetFrameRef> walk_hograspnet(const std::string& root, ImageSource images) {
  const auto sequences = hograspnet_sequences(root);
  const sfs::path r(root), full = r / "source_data", aug = r / "source_augmented";
  const bool have_full = sfs::is_directory(full), have_aug = sfs::is_directory(aug);
  switch (images) {
    case ImageSource::Auto:
      check(have_full || have_aug, root,
            "expected folder " + full.string() + " or " + aug.string() +
                " (at least one image source is required, as the official loader requires)");
      break;
    case ImageSource::Full:
      check(have_full, root, "expected folder " + full.string() + " (--images full)");
      break;
    default:
      check(have_aug, root,
            "expected folder " + aug.string() + " (--images " + image_source_name(images) + ")");
  }
  std::vector<HOGraspNetFrameRef> out;
  const std::regex trial_re("trial_([0-9]+)");
  for (const auto& name : sequences) {
    for (const auto& tr : sfs::directory_iterator(r / "labeling_data" / name)) {
      std::smatch m;
      const std::string tname = tr.path().filename().string();
      if (!tr.is_directory() || !std::regex_match(tname, m, trial_re)) continue;
      const auto ann = tr.path() / "annotation";
      if (!sfs::is_directory(ann)) continue;
      const sfs::path rel = sfs::path(name) / tname;
      ImageSource src = images;
      if (src == ImageSource::Auto)
        src = sfs::is_directory(aug / rel) ? ImageSource::Crop : ImageSource::Full;
      const sfs::path rgb_dir = src == ImageSource::Full   ? full / rel / "rgb"
                                : src == ImageSource::Crop ? aug / rel / "rgb_crop"
                                                           : aug / rel / "rgb_aug";
      const sfs::path depth_dir =
          src == ImageSource::Full ? full / rel / "depth" : aug / rel / "depth_crop";
      for (const auto& cam : sfs::directory_iterator(ann)) {
        if (!cam.is_directory()) continue;
        for (const auto& js : sfs::directory_iterator(cam.path())) {
          if (js.path().extension() != ".json") continue;
          HOGraspNetFrameRef f;
          f.sequence = name;
          f.trial = parse_name_number(m[1].str(), tr.path().string(), "trial");
          f.camera = cam.path().filename().string();
          f.frame = js.path().stem().string();
          f.images = src;
          f.json = js.path().string();
          f.rgb = (rgb_dir / f.camera / (f.frame + ".jpg")).string();
          f.depth = (depth_dir / f.camera / (f.frame + ".png")).string();
          const auto extra = r / "extra_data" / rel;
          f.hand_mask = (extra / "hand_mask" / f.camera / (f.frame + ".png")).string();
          f.obj_mask = (extra / "obj_mask" / f.camera / (f.frame + ".png")).string();
          out.push_back(std::move(f));
        }
      }
    }
  }
  std::sort(out.begin(), out.end(), [](const auto& a, const auto& b) { return a.json < b.json; });
  return out;
}

namespace {

Eigen::Matrix4d to_eigen(const at::Tensor& T) {
  const auto t = T.to(at::kDouble).contiguous();
  Eigen::Matrix4d m;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) m(r, c) = t[r][c].item<double>();
  return m;
}

// The counts of a report (a log line, and a rank's part of a parallel run).
nlohmann::json report_json(const HOGraspNetLabelReport& r) {
  return {{"event", "done"},
          {"frames", r.frames},
          {"written", r.written},
          {"skipped_left", r.skipped_left},
          {"skipped_few_grasps", r.skipped_few_grasps},
          {"train", r.train},
          {"val", r.val},
          {"test", r.test},
          {"full_images", r.full_images},
          {"cropped_images", r.cropped_images}};
}

void add_report(HOGraspNetLabelReport& to, const nlohmann::json& j, const std::string& where) {
  for (auto [key, field] : std::initializer_list<std::pair<const char*, int64_t*>>{
           {"frames", &to.frames},
           {"written", &to.written},
           {"skipped_left", &to.skipped_left},
           {"skipped_few_grasps", &to.skipped_few_grasps},
           {"train", &to.train},
           {"val", &to.val},
           {"test", &to.test},
           {"full_images", &to.full_images},
           {"cropped_images", &to.cropped_images}}) {
    check(j.contains(key) && j[key].is_number_integer() && j[key].get<int64_t>() >= 0, where,
          std::string("field '") + key + "' must be a non-negative integer");
    *field += j[key].get<int64_t>();
  }
}

// A labelling that wrote nothing is an error, not an empty dataset: every frame was skipped, which
// almost always means a wrong unit or a broken object mesh rather than data without grasps.
void require_samples(const HOGraspNetLabelReport& r, const std::string& root) {
  check(r.written > 0, root,
        "no frame was labelled: of " + std::to_string(r.frames) + " frames, " +
            std::to_string(r.skipped_left) + " are left hands and " +
            std::to_string(r.skipped_few_grasps) +
            " had fewer accepted grasps than --min-grasps (check --length-unit and --mesh-unit, "
            "and that the object meshes are closed and outward-facing)");
}

struct ObjectData {
  labels::TriMesh mesh;  // metres, object frame
  std::vector<labels::Grasp> grasps;
};

// Cross-checks of one frame's fields, once their units are applied, so that a field in the
// wrong unit (a root or an object_mat in metres among millimetres) is an error naming it rather
// than a frame skipped for "too few grasps" or labelled wrongly:
//   - the hand, projected with calibration.intrinsic, lies where its 2-D keypoints
//     (hand.projected_2D_pose_per_cam) are: its centroid within the keypoints' box diagonal
//     (at least 30 px) of theirs;
//   - the object touches the hand where the contact map says: the nearest in-contact vertex is
//     within 3 cm of the object's bounding box (a lower bound of the distance to its surface, so
//     a concave object is never refused for it).
void check_frame_consistency(const HOGraspNetFrame& f, const std::string& where,
                             const std::vector<Eigen::Vector3d>& vcam,
                             const Eigen::MatrixX3d& verts_wrist,
                             const Eigen::Matrix4d& T_wrist_obj, const labels::TriMesh& mesh,
                             const HOGraspNetLabelOptions& o) {
  if (!f.projected_2d.empty()) {
    Eigen::Vector2d lo = f.projected_2d[0], hi = lo, kp = Eigen::Vector2d::Zero();
    for (const auto& q : f.projected_2d) {
      lo = lo.cwiseMin(q), hi = hi.cwiseMax(q);
      kp += q / static_cast<double>(f.projected_2d.size());
    }
    Eigen::Vector2d c = Eigen::Vector2d::Zero();
    int n = 0;
    for (const auto& x : vcam) {
      if (x.z() <= 0) continue;
      const Eigen::Vector3d p = f.K * x;
      c += p.head<2>() / p.z();
      ++n;
    }
    check(n > 0, where, "the hand lies behind the camera (calibration.extrinsic)");
    c /= n;
    const double tolerance = std::max(30.0, (hi - lo).norm()), off = (c - kp).norm();
    check(off <= tolerance, where,
          "the hand (Mesh[0].mano_* and hand.mano_xyz_root through calibration.extrinsic and "
          "intrinsic) projects " +
              format_number(off) +
              " px from its 2-D keypoints (hand.projected_2D_pose_per_cam), beyond " +
              format_number(tolerance) +
              " px: a field in other units than the rest (--length-unit " +
              format_number(o.length_unit_m) + " m)?");
  }
  double nearest = std::numeric_limits<double>::infinity();
  if (mesh.vertices.rows() > 0) {
    const Eigen::Vector3d lo = mesh.vertices.colwise().minCoeff().transpose();
    const Eigen::Vector3d hi = mesh.vertices.colwise().maxCoeff().transpose();
    const Eigen::Matrix4d T_obj_wrist = T_wrist_obj.inverse();
    for (int i = 0; i < verts_wrist.rows(); ++i) {
      if (!(f.contact[static_cast<size_t>(i)] > o.contact_threshold)) continue;
      const Eigen::Vector3d p =
          (T_obj_wrist * verts_wrist.row(i).transpose().homogeneous()).head<3>();
      nearest = std::min(nearest, (p - p.cwiseMax(lo).cwiseMin(hi)).norm());
    }
  }
  check(!std::isfinite(nearest) || nearest <= 0.03, where,
        "the object (Mesh[0].object_mat, " + f.object_file + ") is " + format_number(nearest) +
            " m from the nearest hand vertex the contact map puts in contact; a touched object "
            "is within 3 cm (a translation in other units than the rest? --length-unit " +
            format_number(o.length_unit_m) + " m, --mesh-unit " + format_number(o.mesh_unit_m) +
            " m)");
}

}  // namespace

HOGraspNetLabelReport label_hograspnet(const std::string& root, const hand::HandModel& model,
                                       const std::string& out_dir,
                                       const HOGraspNetLabelOptions& o) {
  check(o.split_setup >= 0 && o.split_setup <= 4, "label-hograspnet", "split setup must be 0..4");
  // Units: metres per count or per unit, from a micrometre to a metre (mm is 1e-3); beyond that
  // the unit is not a length unit at all (1e30 made every depth 10^27 m).
  for (const auto& [flag, unit] : {std::pair<const char*, double>{"--length-unit", o.length_unit_m},
                                   {"--mesh-unit", o.mesh_unit_m},
                                   {"--depth-unit", o.depth_unit_m}})
    check(std::isfinite(unit) && unit >= 1e-6 && unit <= 1.0,
          std::string("label-hograspnet ") + flag,
          "must be in [1e-06, 1] metres per unit (1e-3: millimetres), got " + format_number(unit));
  const auto frames = walk_hograspnet(root, o.images);
  check(!frames.empty(), root,
        "no annotation JSON found under labeling_data/[seq]/trial_[k]/annotation/[cam]/");
  const OfficialSplit split(o.split_setup, hograspnet_sequences(root));
  check(o.shard_size > 0, "label-hograspnet", "--shard-size must be positive");
  std::error_code ec;
  sfs::create_directories(out_dir, ec);
  check(!ec, out_dir, "cannot create the output folder: " + ec.message());
  check(o.world >= 1 && o.rank >= 0 && o.rank < o.world, "label-hograspnet",
        "--rank must be in [0, --world), got rank " + std::to_string(o.rank) + " of " +
            std::to_string(o.world));
  HOGraspNetLabelReport rep;
  std::map<int, std::shared_ptr<ObjectData>> objects;
  auto object = [&](const HOGraspNetFrame& f, const std::string& where) {
    auto it = objects.find(f.object_id);
    if (it != objects.end()) return it->second;
    // obj_scanned_models/[id]_[name]/[id]_[name].obj, id zero-padded to two digits.
    char id[8];
    std::snprintf(id, sizeof id, "%02d", f.object_id);
    const std::string stem = std::string(id) + "_" + f.object_name;
    const auto path = sfs::path(root) / "obj_scanned_models" / stem / (stem + ".obj");
    auto od = std::make_shared<ObjectData>();
    od->mesh = labels::load_mesh(path.string(), o.mesh_unit_m * object_scale(f.object_id));
    const Eigen::Vector3d ext =
        od->mesh.vertices.colwise().maxCoeff() - od->mesh.vertices.colwise().minCoeff();
    check(
        ext.maxCoeff() < 1.0 && ext.maxCoeff() > 0.005, path.string() + " (for " + where + ")",
        "object extent " + std::to_string(ext.maxCoeff()) + " m is implausible; check --mesh-unit");
    const labels::RayCaster caster(od->mesh);
    auto ao = o.antipodal;
    ao.seed = static_cast<uint64_t>(f.object_id);
    od->grasps = labels::sample_antipodal(caster, o.gripper, ao).grasps;
    objects[f.object_id] = od;
    return od;
  };
  const auto regions_t = model.data().regions.to(at::kInt).contiguous();
  const std::vector<int> regions(regions_t.data_ptr<int>(),
                                 regions_t.data_ptr<int>() + regions_t.numel());

  nlohmann::json split_json = {{"setup", o.split_setup}};
  if (!split.val_subjects().empty()) split_json["val_subjects"] = split.val_subjects();
  if (!split.test_subjects().empty()) split_json["test_subjects"] = split.test_subjects();
  if (!split.val_pairs().empty()) {
    nlohmann::json pairs = nlohmann::json::array();
    for (const auto& [obj, grasp] : split.val_pairs()) pairs.push_back({obj, grasp});
    split_json["val_object_grasp_pairs"] = pairs;
  }
  ShardInfo info{"hograspnet", o.crop_size,
                 nlohmann::json({{"split_setup", o.split_setup},
                                 {"split", split_json},
                                 {"images", image_source_name(o.images)},
                                 {"contact_threshold", o.contact_threshold},
                                 {"match_radius", o.match_radius},
                                 {"gripper", o.gripper.name},
                                 {"length_unit_m", o.length_unit_m},
                                 {"mesh_unit_m", o.mesh_unit_m},
                                 {"hand_noise", o.hand_noise.to_json()},
                                 {"noise_seed", o.noise_seed}})
                     .dump(),
                 /*resume=*/""};  // per block, set when the block's shard is written
  // Frames are labelled in blocks of shard_size: block b (frames [b·S, (b+1)·S) of the sorted
  // walk) becomes shard b, with fewer samples where frames were skipped and no file where all
  // were. A parallel run's rank r takes the blocks b ≡ r (mod W), so its shards are those a
  // single process writes.
  const bool parallel = o.world > 1;
  const int64_t nframes = static_cast<int64_t>(frames.size()), S = o.shard_size;
  const int64_t nblocks = (nframes + S - 1) / S;
  int64_t mine = 0;
  for (int64_t b = o.rank; b < nblocks; b += o.world) mine += std::min(S, nframes - b * S);
  const std::string rank_tag =
      parallel ? ".rank-" + std::to_string(o.rank) + "-of-" + std::to_string(o.world) : "";
  // What the ranks must share beyond the shards' options: the blocks (shard size) and the
  // frames they cut (a rank walking a partial copy of the tree must not merge). std::hash is
  // enough: every rank runs this same binary.
  std::vector<std::string> rel_paths;
  std::string walk;
  for (const auto& f : frames) {
    rel_paths.push_back(sfs::path(f.json).lexically_relative(root).generic_string());
    walk += rel_paths.back() + "\n";
  }
  const std::string part_prov =
      nlohmann::json({{"options", info.options_json},
                      {"shard_size", S},
                      {"frames", nframes},
                      {"walk_hash", std::to_string(std::hash<std::string>{}(walk))}})
          .dump();
  begin_rank(out_dir, "label", o.rank, o.world, "label-hograspnet", part_prov);
  std::vector<Sample> buffer;
  ShardSetWriter set(out_dir, "hograspnet", nlohmann::json::parse(info.options_json));
  nlohmann::json my_shards = nlohmann::json::array();  // parallel: this rank's shards
  JsonlLog log((sfs::path(out_dir) / ("label_log" + rank_tag + ".jsonl")).string());
  // Resuming: a block's shard stores (attribute `resume`) the block's identity — every input of
  // its labelling: the shards' options, the settings not recorded there (crop, grasp counts,
  // depth unit, gripper, antipodal sampler), a digest of the hand model, the labelling version,
  // the block size and index, and a hash of the annotation paths the block cut from the walk —
  // and the counts its labelling added to the report. A shard whose identity matches is kept as
  // it is and its counts are added back, so a killed run (or one rank of a parallel run) redoes
  // only the blocks it had not finished. A block all of whose frames were skipped has no shard
  // and is labelled again. Each frame enters the identity by its annotation's path and content
  // and by the size and modification time of its images and masks, so an annotation edited in
  // place, or another --root with the same layout, is labelled again rather than taken from a
  // shard of other data. (The scanned object meshes are not in it.)
  const auto& md = model.data();
  std::string hand_digest;
  for (const auto* t : {&md.v_template, &md.shapedirs, &md.J_regressor, &md.weights, &md.regions}) {
    const auto c = t->to(at::kDouble).contiguous();
    hand_digest.append(reinterpret_cast<const char*>(c.data_ptr<double>()),
                       static_cast<size_t>(c.numel()) * sizeof(double));
  }
  const nlohmann::json settings = {
      {"labeller_version", kLabellerVersion},
      {"crop_size", o.crop_size},
      {"crop_rescale", o.crop_rescale},
      {"min_grasps", o.min_grasps},
      {"max_grasps", o.max_grasps},
      {"depth_unit_m", o.depth_unit_m},
      {"gripper", labels::gripper_json(o.gripper)},
      {"antipodal",
       {{"num_points", o.antipodal.num_points},
        {"rays_per_point", o.antipodal.rays_per_point},
        {"cone", o.antipodal.cone},
        {"friction", o.antipodal.friction},
        {"approaches", o.antipodal.approaches},
        {"min_width", o.antipodal.min_width}}},
      {"hand_model", std::to_string(std::hash<std::string>{}(hand_digest))}};
  auto block_frames = [&](int64_t block) { return std::min(S, nframes - block * S); };
  // One frame's part of its block's identity (see above).
  auto fingerprint = [&](const HOGraspNetFrameRef& f, const std::string& rel) {
    std::string p = rel + "\n" +
                    std::to_string(std::hash<std::string>{}(
                        fs::read_input_file(f.json, "the annotation file", limits::kMaxJsonBytes)));
    for (const auto* image : {&f.rgb, &f.depth, &f.hand_mask, &f.obj_mask}) {
      std::error_code err;
      const auto size = sfs::file_size(*image, err);
      if (err) {
        p += " -";
        continue;
      }
      const auto when = sfs::last_write_time(*image, err).time_since_epoch().count();
      p += " " + std::to_string(size) + "@" + std::to_string(err ? 0 : when);
    }
    return p + "\n";
  };
  auto block_identity = [&](int64_t block) {
    std::string cut;
    for (int64_t i = block * S; i < block * S + block_frames(block); ++i)
      cut += fingerprint(frames[static_cast<size_t>(i)], rel_paths[static_cast<size_t>(i)]);
    return nlohmann::json({{"options", info.options_json},
                           {"settings", settings},
                           {"shard_size", S},
                           {"block", block},
                           {"frames_hash", std::to_string(std::hash<std::string>{}(cut))}})
        .dump();
  };
  nlohmann::json at_block_start = report_json(rep);  // the counts when the open block began
  auto counts_since = [&at_block_start](const HOGraspNetLabelReport& now) {
    auto a = report_json(now);
    a.erase("event");
    for (auto& [key, v] : a.items()) v = v.get<int64_t>() - at_block_start[key].get<int64_t>();
    return a;
  };
  auto record = [&](int64_t block, const std::string& name, int64_t n, bool reused) {
    rep.shards.push_back(name);
    if (parallel)
      my_shards.push_back({{"file", name}, {"samples", n}, {"block", block}});
    else
      set.keep(n, {{"file", name}});
    log.write(
        nlohmann::json({{"event", "shard"}, {"file", name}, {"samples", n}, {"reused", reused}})
            .dump());
  };
  // The open block's identity, taken once when the block starts (before its frames are read):
  // both the check of a finished shard and the shard written for it use this one.
  std::string open_identity;
  auto flush = [&](int64_t block) {
    if (buffer.empty()) return;
    const auto name = ShardSetWriter::shard_name(block);
    ShardInfo with_resume = info;
    with_resume.resume =
        nlohmann::json({{"identity", open_identity}, {"counts", counts_since(rep)}}).dump();
    write_shard((sfs::path(out_dir) / name).string(), buffer, with_resume);
    record(block, name, static_cast<int64_t>(buffer.size()), false);
    buffer.clear();
  };
  // The finished shard of `block` from an earlier run of these same options, if there is one:
  // its counts are added to the report and it is recorded as written.
  auto keep_finished = [&](int64_t block) {
    const auto name = ShardSetWriter::shard_name(block);
    const auto path = (sfs::path(out_dir) / name).string();
    if (!sfs::exists(path)) return false;
    nlohmann::json stored;
    int64_t n = 0;
    try {
      const ShardReader r(path);
      if (r.info().options_json != info.options_json || r.info().crop_size != info.crop_size ||
          r.info().resume.empty())
        return false;
      stored = nlohmann::json::parse(r.info().resume);
      n = r.size();
    } catch (const std::exception&) {
      return false;  // an unreadable leftover (a kill mid-write leaves none: writes are atomic)
    }
    if (!stored.is_object() || !stored.contains("identity") ||
        stored["identity"] != open_identity || !stored.contains("counts") ||
        !stored["counts"].is_object())
      return false;
    HOGraspNetLabelReport counts;
    try {
      add_report(counts, stored["counts"], path);
    } catch (const Error&) {
      return false;  // counts we cannot trust: label the block again
    }
    if (counts.written != n || counts.frames != block_frames(block)) return false;
    add_report(rep, stored["counts"], path);
    record(block, name, n, true);
    return true;
  };
  Progress bar(
      parallel ? "label-hograspnet[" + std::to_string(o.rank) + "/" + std::to_string(o.world) + "]"
               : std::string("label-hograspnet"),
      mine, "frames");
  int64_t open_block = -1;  // the block whose samples `buffer` holds
  for (int64_t fi = 0; fi < nframes; ++fi) {
    const int64_t block = fi / S;
    const bool mine_block = block % o.world == o.rank;
    if (block != open_block) {
      if (open_block >= 0) flush(open_block);
      open_block = block;
      at_block_start = report_json(rep);
      if (mine_block) open_identity = block_identity(block);
      if (mine_block && keep_finished(block)) {
        bar.advance(block_frames(block), "kept " + ShardSetWriter::shard_name(block));
        fi = (block + 1) * S - 1;
        continue;
      }
    }
    if (!mine_block) {
      fi = (block + 1) * S - 1;  // the next block
      continue;
    }
    const auto& ref = frames[static_cast<size_t>(fi)];
    ++rep.frames;
    const HOGraspNetFrame f = read_hograspnet_frame(ref.json);
    if (f.mano_side != "right") {
      ++rep.skipped_left;
      bar.advance(1);
      continue;
    }
    const auto f64 = at::TensorOptions().dtype(at::kDouble);
    hand::HOGraspNetHand h;
    h.mano_trans = at::tensor(std::vector<double>(f.mano_trans.begin(), f.mano_trans.end()), f64)
                       .reshape({1, 3});
    h.mano_pose = at::tensor(std::vector<double>(f.mano_pose.begin(), f.mano_pose.end()), f64)
                      .reshape({1, 45});
    h.mano_betas = at::tensor(std::vector<double>(f.mano_betas.begin(), f.mano_betas.end()), f64)
                       .reshape({1, 10});
    h.mano_scale = f.mano_scale;
    h.mano_xyz_root =
        at::tensor(std::vector<double>(f.mano_xyz_root.begin(), f.mano_xyz_root.end()), f64);
    const auto out = hand::hograspnet_forward(model, h);
    const Eigen::Matrix4d T_world_wrist = to_eigen(out.T_out_wrist[0]);
    Eigen::Matrix4d T_cam_world = Eigen::Matrix4d::Identity();
    T_cam_world.topRows<3>() = f.extrinsic;
    T_cam_world.block<3, 1>(0, 3) *= o.length_unit_m;
    Eigen::Matrix4d T_world_obj = f.object_mat;
    T_world_obj.block<3, 1>(0, 3) *= o.length_unit_m;
    const Eigen::Matrix4d T_wrist_world = T_world_wrist.inverse();
    const Eigen::Matrix4d T_wrist_obj = T_wrist_world * T_world_obj;
    const auto od = object(f, ref.json);

    Sample s;
    s.index = fi;
    s.class_id = f.class_id;
    s.object_family = s.object_instance = f.object_id;
    const auto seq = parse_sequence_name(ref.sequence);
    s.split = split(seq, ref.trial, ref.camera);
    std::copy(f.mano_pose.begin(), f.mano_pose.end(), s.hand_pose.begin());
    std::copy(f.mano_betas.begin(), f.mano_betas.end(), s.hand_shape.begin());
    s.T_cam_wrist = T_cam_world * T_world_wrist;
    s.T_wrist_obj = T_wrist_obj;
    // Units, once they are applied: the hand in front of the camera at a working distance, and
    // the object in the hand. A wrong --length-unit (or a translation in other units) fails here
    // naming the fields, not later as a projection "behind the camera" or "0 grasps".
    {
      const double z = s.T_cam_wrist(2, 3), reach = T_wrist_obj.block<3, 1>(0, 3).norm();
      check(z > 0.05 && z < limits::kMaxTranslation, ref.json,
            "the wrist is at depth " + format_number(z) +
                " m in the camera (calibration.extrinsic with Mesh[0].mano_trans / "
                "hand.mano_xyz_root, "
                "in units of --length-unit " +
                format_number(o.length_unit_m) +
                " m); expected 0.05 to 20 m in front of the camera");
      check(reach < 1.0, ref.json,
            "the object (Mesh[0].object_mat) is " + format_number(reach) +
                " m from the wrist; a held object is within 1 m (check --length-unit)");
    }
    const auto V = out.vertices[0].contiguous();
    const double* v = V.data_ptr<double>();
    Eigen::MatrixX3d verts(hand::kNumVerts, 3);
    std::vector<Eigen::Vector3d> vcam;
    s.hand_vertices.resize(hand::kNumVerts * 3);
    for (int64_t i = 0; i < hand::kNumVerts; ++i) {
      const Eigen::Vector4d w(v[3 * i], v[3 * i + 1], v[3 * i + 2], 1.0);
      const Eigen::Vector4d x = T_wrist_world * w;
      verts.row(i) = x.head<3>().transpose();
      vcam.push_back((T_cam_world * w).head<3>());
      for (int k = 0; k < 3; ++k)
        s.hand_vertices[static_cast<size_t>(3 * i + k)] = static_cast<float>(x(k));
    }
    s.contact.assign(f.contact.begin(), f.contact.end());
    check_frame_consistency(f, ref.json, vcam, verts, T_wrist_obj, od->mesh, o);
    std::vector<bool> in_contact(hand::kNumVerts);
    for (size_t i = 0; i < in_contact.size(); ++i)
      in_contact[i] = f.contact[i] > o.contact_threshold;
    const Eigen::Isometry3d Two(T_wrist_obj);
    for (const auto& g : od->grasps) {
      const std::array<Eigen::Vector3d, 2> jaws = {Two * g.contacts[0], Two * g.contacts[1]};
      const auto m = labels::match_contacts(jaws, verts, in_contact, regions, o.match_radius);
      if (!m.accepted) continue;
      s.T_wrist_grasp.push_back(T_wrist_obj * g.T_obj_grasp.matrix());
      s.grasp_width.push_back(g.width);
      s.grasp_regions.push_back({m.jaws[0].region, m.jaws[1].region});
      if (s.num_grasps() >= o.max_grasps) break;
    }
    if (s.num_grasps() < o.min_grasps) {
      ++rep.skipped_few_grasps;
      bar.advance(1);
      continue;
    }
    {
      Eigen::Vector3d centre = Eigen::Vector3d::Zero();
      for (const auto& p : vcam) centre += p / static_cast<double>(vcam.size());
      Rng noise_rng = Rng::of(o.noise_seed, stream::kHandNoise, static_cast<uint64_t>(fi + 1));
      s.estimate = perturb_hand(o.hand_noise, s.hand_pose, s.hand_shape, s.T_cam_wrist,
                                fingers_in_contact(s.contact, regions, o.contact_threshold), centre,
                                noise_rng);
    }
    // The image the network crop is taken from: the full frame, or the cropped release's
    // 640x480 box (same camera, principal point shifted by the box corner).
    render::Intrinsics full;
    full.fx = f.K(0, 0);
    full.fy = f.K(1, 1);
    full.cx = f.K(0, 2);
    full.cy = f.K(1, 2);
    full.width = f.image_width;
    full.height = f.image_height;
    full.validate(ref.json + ": calibration.intrinsic");
    render::Intrinsics cam = full;
    int ox = 0, oy = 0;
    if (ref.images != ImageSource::Full) {
      const auto box = hograspnet_crop(f.projected_2d, f.image_width, f.image_height,
                                       ref.json + ": hand.projected_2D_pose_per_cam");
      ox = box.x0;
      oy = box.y0;
      cam.cx -= ox;
      cam.cy -= oy;
      cam.width = box.width;
      cam.height = box.height;
    }
    const auto crop = render::wilor_crop(render::bounding_box(cam, vcam), o.crop_rescale);
    s.K = cam.K();
    s.image_size = {cam.width, cam.height};
    s.crop_box = {crop.x0, crop.y0, crop.side};
    const std::string kind = ref.images == ImageSource::Full ? "full frame" : "640x480 crop";
    auto check_size = [&](int w, int ht, const std::string& path) {
      check(w == cam.width && ht == cam.height, path,
            "image is " + std::to_string(w) + "x" + std::to_string(ht) + " but a " + kind +
                " of this annotation is " + std::to_string(cam.width) + "x" +
                std::to_string(cam.height));
    };
    // Sizes from the headers, before the pixels are decoded.
    const auto rgb_file = render::read_image(ref.rgb, "image file");
    check_size(rgb_file.width, rgb_file.height, ref.rgb);
    s.rgb = render::crop_rgb(render::decode_rgb(rgb_file), crop, o.crop_size);
    const size_t px = static_cast<size_t>(o.crop_size) * static_cast<size_t>(o.crop_size);
    s.depth.assign(px, 0.f);
    if (sfs::exists(ref.depth)) {
      const auto depth_file = render::read_image(ref.depth, "depth file");
      check_size(depth_file.width, depth_file.height, ref.depth);
      const auto depth = render::decode_depth_png16(depth_file, o.depth_unit_m);
      // The checks of every depth file (render/image_io.hpp): finite, within 20 m once
      // --depth-unit is applied (a frame of 65535s, or a wrong unit, fails here), measured.
      render::validate_depth(
          depth, ref.depth + " (with --depth-unit " + format_number(o.depth_unit_m) + " m)");
      s.depth = render::crop_depth(depth, crop, o.crop_size);
    }
    // Masks (extra_data) are full frames; a crop-sized mask is taken as already cropped.
    auto mask = [&](const std::string& path, uint8_t label) {
      const auto m = render::load_rgb(path);
      render::CropBox box = crop;
      if (m.width == full.width && m.height == full.height) {
        box.x0 += ox;
        box.y0 += oy;
      } else {
        check_size(m.width, m.height, path);
      }
      return render::crop_mask(m, box, o.crop_size, label);
    };
    s.mask.assign(px, 0);
    if (sfs::exists(ref.obj_mask)) s.mask = mask(ref.obj_mask, 2);
    if (sfs::exists(ref.hand_mask)) {
      const auto hm = mask(ref.hand_mask, 1);
      for (size_t i = 0; i < px; ++i)
        if (hm[i]) s.mask[i] = 1;
    }
    (ref.images == ImageSource::Full ? rep.full_images : rep.cropped_images) += 1;
    (s.split == SplitTag::Train ? rep.train : s.split == SplitTag::Val ? rep.val : rep.test) += 1;
    buffer.push_back(std::move(s));
    ++rep.written;
    bar.advance(1);
  }
  if (open_block >= 0) flush(open_block);
  bar.finish();
  if (!parallel) {
    require_samples(rep, root);
    set.finish();
    rep.manifest_written = true;
    log.write(report_json(rep).dump());
    return rep;
  }
  // This rank's part; the rank that finds every part present sums the reports and writes the
  // manifest (shards in block order).
  auto mine_json = report_json(rep);
  mine_json["shards"] = my_shards;
  write_rank_part(out_dir, "label", o.rank, o.world, part_prov, mine_json);
  std::string waiting;
  const auto parts = read_rank_parts(out_dir, "label", o.world, part_prov, waiting);
  if (!parts) {
    log.write(nlohmann::json({{"event", "waiting"}, {"reason", waiting}}).dump());
    return rep;
  }
  HOGraspNetLabelReport all;
  std::map<int64_t, nlohmann::json> blocks;
  for (int r = 0; r < o.world; ++r) {
    const auto& j = (*parts)[static_cast<size_t>(r)];
    const auto where = rank_part_path(out_dir, "label", r, o.world);
    add_report(all, j, where);
    check(j.contains("shards") && j["shards"].is_array(), where, "field 'shards' must be an array");
    for (const auto& e : j["shards"]) {
      check(e.is_object() && e.contains("block") && e["block"].is_number_integer() &&
                e.contains("file") && e["file"].is_string() && e.contains("samples") &&
                e["samples"].is_number_integer(),
            where, "every shard entry needs 'file', integer 'samples' and 'block'");
      const auto b = e["block"].get<int64_t>();
      check(b >= 0 && b < nblocks && b % o.world == r &&
                e["file"].get<std::string>() == ShardSetWriter::shard_name(b) &&
                blocks.emplace(b, e).second,
            where,
            "lists shard " + e["file"].get<std::string>() + " of block " + std::to_string(b) +
                ", which is not one of rank " + std::to_string(r) + "'s blocks");
    }
  }
  check(all.frames == nframes, out_dir,
        "the ranks' parts cover " + std::to_string(all.frames) + " frames, the walk has " +
            std::to_string(nframes) + " (re-run the ranks)");
  for (const auto& [b, e] : blocks) {
    const auto name = e["file"].get<std::string>();
    const ShardReader reader((sfs::path(out_dir) / name).string());
    check(reader.size() == e["samples"].get<int64_t>() &&
              reader.info().options_json == info.options_json,
          (sfs::path(out_dir) / name).string(),
          "does not match its rank's part (re-run that rank)");
    set.keep(reader.size(), {{"file", name}});
    all.shards.push_back(name);
  }
  require_samples(all, root);
  set.finish();
  all.manifest_written = true;
  log.write(report_json(all).dump());
  return all;
}

}  // namespace hgf::data
