#include "data/hograspnet_label.hpp"

#include <ATen/ATen.h>

#include <algorithm>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <regex>

#include "core/error.hpp"
#include "core/fs.hpp"
#include "core/progress.hpp"
#include "data/hograspnet.hpp"
#include "data/shard.hpp"
#include "hand/mano.hpp"
#include "labels/raycast.hpp"
#include "render/image_io.hpp"

namespace hgf::data {

namespace sfs = std::filesystem;

std::vector<HOGraspNetFrameRef> walk_hograspnet(const std::string& root) {
  check(sfs::is_directory(root), root, "HOGraspNet data folder does not exist");
  std::vector<HOGraspNetFrameRef> out;
  const std::regex trial_re("trial_([0-9]+)");
  for (const auto& seq : sfs::directory_iterator(root)) {
    if (!seq.is_directory()) continue;
    const std::string name = seq.path().filename().string();
    try {
      parse_sequence_name(name);
    } catch (const Error&) {
      continue;  // obj_scanned_models and other non-sequence folders
    }
    for (const auto& tr : sfs::directory_iterator(seq.path())) {
      std::smatch m;
      const std::string tname = tr.path().filename().string();
      if (!tr.is_directory() || !std::regex_match(tname, m, trial_re)) continue;
      const auto ann = tr.path() / "labeling_data" / "annotation";
      if (!sfs::is_directory(ann)) continue;
      for (const auto& cam : sfs::directory_iterator(ann)) {
        if (!cam.is_directory()) continue;
        for (const auto& js : sfs::directory_iterator(cam.path())) {
          if (js.path().extension() != ".json") continue;
          HOGraspNetFrameRef r;
          r.sequence = name;
          r.trial = std::stoi(m[1].str());
          r.camera = cam.path().filename().string();
          r.frame = js.path().stem().string();
          r.json = js.path().string();
          const auto t = tr.path();
          r.rgb = (t / "source_data" / "rgb" / r.camera / (r.frame + ".jpg")).string();
          r.depth = (t / "source_data" / "depth" / r.camera / (r.frame + ".png")).string();
          r.hand_mask = (t / "extra_data" / "hand_mask" / r.camera / (r.frame + ".png")).string();
          r.obj_mask = (t / "extra_data" / "obj_mask" / r.camera / (r.frame + ".png")).string();
          out.push_back(std::move(r));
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

struct ObjectData {
  labels::TriMesh mesh;  // metres, object frame
  std::vector<labels::Grasp> grasps;
};

}  // namespace

HOGraspNetLabelReport label_hograspnet(const std::string& root, const hand::HandModel& model,
                                       const std::string& out_dir,
                                       const HOGraspNetLabelOptions& o) {
  check(o.split_setup >= 0 && o.split_setup <= 4, "label-hograspnet", "split setup must be 0..4");
  const auto frames = walk_hograspnet(root);
  check(!frames.empty(), root,
        "no annotation JSON found under [sequence]/trial_[k]/labeling_data/annotation/[cam]/");
  std::error_code ec;
  sfs::create_directories(out_dir, ec);
  check(!ec, out_dir, "cannot create the output folder: " + ec.message());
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

  ShardInfo info{"hograspnet", o.crop_size,
                 nlohmann::json({{"split_setup", o.split_setup},
                                 {"contact_threshold", o.contact_threshold},
                                 {"match_radius", o.match_radius},
                                 {"gripper", o.gripper.name},
                                 {"length_unit_m", o.length_unit_m},
                                 {"mesh_unit_m", o.mesh_unit_m}})
                     .dump()};
  std::vector<Sample> buffer;
  nlohmann::json shards = nlohmann::json::array();
  auto flush = [&](bool last) {
    if (buffer.empty() && !last) return;
    if (!buffer.empty()) {
      char name[32];
      std::snprintf(name, sizeof name, "shard-%05zu.h5", rep.shards.size());
      write_shard((sfs::path(out_dir) / name).string(), buffer, info);
      shards.push_back({{"file", name}, {"samples", buffer.size()}});
      rep.shards.push_back(name);
      buffer.clear();
    }
    nlohmann::json manifest = {{"schema", kShardSchema},
                               {"version", kShardVersion},
                               {"source", "hograspnet"},
                               {"complete", last},
                               {"options", nlohmann::json::parse(info.options_json)},
                               {"shards", shards}};
    fs::write_file_atomic((sfs::path(out_dir) / "manifest.json").string(), manifest.dump(2) + "\n");
  };
  JsonlLog log((sfs::path(out_dir) / "label_log.jsonl").string());
  Progress bar("label-hograspnet", static_cast<int64_t>(frames.size()), "frames");
  for (const auto& ref : frames) {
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
    s.index = rep.frames - 1;
    s.class_id = f.class_id;
    s.object_family = s.object_instance = f.object_id;
    const auto seq = parse_sequence_name(ref.sequence);
    s.split = official_split(o.split_setup, seq, ref.trial, ref.camera) == Split::Test
                  ? SplitTag::Test
                  : SplitTag::Train;
    std::copy(f.mano_pose.begin(), f.mano_pose.end(), s.hand_pose.begin());
    std::copy(f.mano_betas.begin(), f.mano_betas.end(), s.hand_shape.begin());
    s.T_cam_wrist = T_cam_world * T_world_wrist;
    s.T_wrist_obj = T_wrist_obj;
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
    // Image crop around the projected hand (the deployment crop rule).
    render::Intrinsics cam;
    cam.fx = f.K(0, 0);
    cam.fy = f.K(1, 1);
    cam.cx = f.K(0, 2);
    cam.cy = f.K(1, 2);
    cam.width = f.image_width;
    cam.height = f.image_height;
    cam.validate(ref.json + ": calibration.intrinsic");
    const auto crop = render::wilor_crop(render::bounding_box(cam, vcam), o.crop_rescale);
    s.K = cam.K();
    s.image_size = {cam.width, cam.height};
    s.crop_box = {crop.x0, crop.y0, crop.side};
    const auto rgb = render::load_rgb(ref.rgb);
    check(rgb.width == cam.width && rgb.height == cam.height, ref.rgb,
          "image is " + std::to_string(rgb.width) + "x" + std::to_string(rgb.height) +
              " but the annotation says " + std::to_string(cam.width) + "x" +
              std::to_string(cam.height));
    s.rgb = render::crop_rgb(rgb, crop, o.crop_size);
    const size_t px = static_cast<size_t>(o.crop_size) * static_cast<size_t>(o.crop_size);
    s.depth = sfs::exists(ref.depth)
                  ? render::crop_depth(render::load_depth_png16(ref.depth, o.depth_unit_m), crop,
                                       o.crop_size)
                  : std::vector<float>(px, 0.f);
    s.mask.assign(px, 0);
    if (sfs::exists(ref.obj_mask))
      s.mask = render::crop_mask(render::load_rgb(ref.obj_mask), crop, o.crop_size, 2);
    if (sfs::exists(ref.hand_mask)) {
      const auto hm = render::crop_mask(render::load_rgb(ref.hand_mask), crop, o.crop_size, 1);
      for (size_t i = 0; i < px; ++i)
        if (hm[i]) s.mask[i] = 1;
    }
    buffer.push_back(std::move(s));
    ++rep.written;
    bar.advance(1);
    if (static_cast<int>(buffer.size()) >= o.shard_size) flush(false);
  }
  flush(true);
  bar.finish();
  log.write(nlohmann::json({{"event", "done"},
                            {"frames", rep.frames},
                            {"written", rep.written},
                            {"skipped_left", rep.skipped_left},
                            {"skipped_few_grasps", rep.skipped_few_grasps}})
                .dump());
  return rep;
}

}  // namespace hgf::data
