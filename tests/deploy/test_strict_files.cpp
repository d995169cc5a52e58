// Strict parsing of the files users bring from other tools (#17): unknown top-level fields,
// poses in millimetres, rotations near and far from SO(3), OBJ records tinyobjloader would read
// as 0, meshes at a wrong scale, degenerate or inside-out, and dataset manifests naming a shard
// twice or outside the folder. Each expectation is derived here (a rotation's orthonormality,
// a tetrahedron's faces), not taken from the code's output.
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <Eigen/Geometry>
#include <filesystem>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>

#include "core/fs.hpp"
#include "core/npy.hpp"
#include "core/safetensors.hpp"
#include "data/hograspnet.hpp"
#include "data/shard.hpp"
#include "data/synth.hpp"
#include "deploy/inputs.hpp"
#include "geometry/pose_io.hpp"
#include "hand/mano.hpp"
#include "labels/gripper.hpp"
#include "labels/mesh.hpp"
#include "support/errors.hpp"
#include "support/scratch.hpp"

namespace hgf {
namespace {

std::string put(const std::string& dir, const std::string& name, const std::string& text) {
  const auto p = dir + "/" + name;
  std::ofstream(p) << text;
  return p;
}

TEST(StrictFiles, UnknownTopLevelFieldsAreErrorsInEveryDeploymentFile) {
  const auto dir = test::scratch_dir("strict", "fields");
  auto e = test::error_of(
      [&] { deploy::load_hands(put(dir, "h.json", R"({"focal_lenght": 600, "hands": []})")); });
  EXPECT_EQ(e, dir +
                   "/h.json: unknown field 'focal_lenght' (expected hands, image_size, "
                   "focal_length)");
  e = test::error_of([&] {
    deploy::load_intrinsics(put(
        dir, "k.json",
        R"({"fx": 600, "fy": 600, "cx": 320, "cy": 240, "width": 640, "height": 480, "k1": 0.1})"));
  });
  EXPECT_NE(e.find("k.json: unknown field 'k1'"), std::string::npos) << e;
  e = test::error_of([&] {
    deploy::load_extrinsics(
        put(dir, "x.json",
            R"({"T_base_cam": [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]], "T_cam_base": 1})"));
  });
  EXPECT_NE(e.find("x.json: unknown field 'T_cam_base'"), std::string::npos) << e;
  e = test::error_of([&] {
    labels::load_gripper(put(dir, "g.json",
                             R"({"max_opening": 0.085, "collision_margn": 0.005,
      "finger": {"thickness": 0.008, "width": 0.022, "length": 0.045, "tip_depth": 0.012},
      "palm": {"size": [0.11, 0.06, 0.05]}})"));
  });
  EXPECT_NE(e.find("unknown key 'collision_margn'"), std::string::npos) << e;
  e = test::error_of([&] {
    labels::load_gripper(put(dir, "g2.json",
                             R"({"max_opening": 0.085, "collision_margin": 0.005,
      "finger": {"thickness": 0.008, "width": 0.022, "length": 0.045, "tipdepth": 0.012},
      "palm": {"size": [0.11, 0.06, 0.05]}})"));
  });
  EXPECT_NE(e.find("unknown key 'finger.tipdepth'"), std::string::npos) << e;
}

nlohmann::json pose_json(const Eigen::Matrix3d& R, const Eigen::Vector3d& t) {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.topLeftCorner<3, 3>() = R;
  T.topRightCorner<3, 1>() = t;
  return pose_to_json(T);
}

TEST(StrictFiles, PosesAreMetresAndTheirRotationsExact) {
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).matrix();
  // A translation in millimetres (450 mm read as 450 m) is refused.
  auto e = test::error_of([&] {
    pose_from_json(pose_json(R, {450, 0, 700}), "ext.json: T_base_cam");
  });
  EXPECT_NE(e.find("ext.json: T_base_cam: the translation is 832.165849 m long"), std::string::npos)
      << e;
  // A rotation rounded or sheared within 1e-4 comes back as an exact rotation, close to it.
  Eigen::Matrix3d S = R;
  S(0, 1) += 2e-5;
  const auto T = pose_from_json(pose_json(S, {0.1, 0.2, 0.3}), "p");
  const Eigen::Matrix3d Q = T.topLeftCorner<3, 3>();
  EXPECT_LT((Q.transpose() * Q - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), 1e-14);
  EXPECT_NEAR(Q.determinant(), 1.0, 1e-14);
  EXPECT_LT((Q - R).cwiseAbs().maxCoeff(), 3e-5);
  // An exact rotation is kept bit for bit.
  const auto E = pose_from_json(pose_json(Eigen::Matrix3d::Identity(), {0, 0, 0}), "p");
  EXPECT_TRUE((E == Eigen::Matrix4d::Identity()));
  // A shear of 1e-3 is beyond the tolerance.
  S = R;
  S(0, 1) += 1e-3;
  e = test::error_of([&] { pose_from_json(pose_json(S, {0, 0, 0}), "p"); });
  EXPECT_NE(e.find("p: the rotation block is not a rotation matrix (max |RᵀR - I| = "),
            std::string::npos)
      << e;
}

// The corner tetrahedron (0, a e_x, a e_y, a e_z), a = 0.1 m, volume a³ / 6. Outward faces:
// (v1 v3 v2) has normal (v3 - v1) x (v2 - v1) = -a² e_z, and likewise for the others.
std::string tetra_obj(bool inside_out, const std::string& extra = "") {
  std::string s = "v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 0.1\n";
  s += inside_out ? "f 1 2 3\nf 1 4 2\nf 1 3 4\nf 2 4 3\n" : "f 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n";
  return s + extra;
}

TEST(StrictFiles, ObjRecordsAndMeshGeometryAreCheckedBeforeUse) {
  const auto dir = test::scratch_dir("strict", "mesh");
  const auto ok = labels::load_mesh(put(dir, "ok.obj", tetra_obj(false)));
  // The corner tetrahedron: a³ / 6 (tinyobjloader stores float32 coordinates).
  EXPECT_NEAR(ok.volume(), 0.1 * 0.1 * 0.1 / 6, 1e-10);
  for (const auto& [text, message] : std::vector<std::pair<std::string, std::string>>{
           {"v 0 0 nan\n", "ok2.obj:5: vertex coordinate 'nan' is not a finite number"},
           {"v 0 abc 0\n", "ok2.obj:5: vertex coordinate 'abc' is not a finite number"},
           {"v 0 0\n", "ok2.obj:5: a vertex needs x y z (optionally w or r g b), found 2"},
           {"f 1.5 2 3\n", "ok2.obj:5: face index '1.5' is not a non-zero integer"},
           {"f 1/x 2 3\n", "ok2.obj:5: face index '1/x' is not a non-zero integer"},
           {"f 18446744073709551617 2 3\n",  // 2^64 + 1: wrapped onto vertex 1 before
            "ok2.obj:5: face index '18446744073709551617' is out of range"},
           {"f 1 2\n", "ok2.obj:5: a face needs at least 3 vertices"}}) {
    // The bad record goes after the 4 vertices (line 5), before the faces.
    std::string obj = tetra_obj(false);
    obj.insert(obj.find("f "), text);
    const auto e = test::error_of([&] { labels::load_mesh(put(dir, "ok2.obj", obj)); });
    EXPECT_NE(e.find(message), std::string::npos) << text << " -> " << e;
  }
  // Texture and normal indices are fine.
  std::string tn =
      "v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 0.1\nvt 0 0\nvn 0 0 1\n"
      "f 1/1/1 3/1/1 2/1/1\nf 1//1 2//1 4//1\nf 1 4 3\nf -3 -2 -1\n";
  EXPECT_EQ(labels::load_mesh(put(dir, "tn.obj", tn)).faces.rows(), 4);
  // A wrong scale (the Embree assertion of #17) and a mesh the size of a building.
  auto e = test::error_of([&] { labels::load_mesh(dir + "/ok.obj", 1e-200); });
  EXPECT_NE(e.find("an object must span 1 mm to 10 m"), std::string::npos) << e;
  e = test::error_of([&] { labels::load_mesh(dir + "/ok.obj", 1000.0); });
  EXPECT_NE(e.find("the mesh spans 173.2"), std::string::npos) << e;
  // Coincident vertices make a zero-area triangle: dropped, the 4 real ones kept.
  const auto deg = labels::load_mesh(put(dir, "deg.obj", tetra_obj(false, "v 0 0 0\nf 1 5 2\n")));
  EXPECT_EQ(deg.faces.rows(), 4);
  // An open surface (three faces of the tetrahedron, whichever way wound) is not judged.
  EXPECT_EQ(labels::load_mesh(put(dir, "open.obj",
                                  "v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 0.1\n"
                                  "f 1 2 3\nf 1 4 2\nf 1 3 4\n"))
                .faces.rows(),
            3);
  // A folder (or FIFO, or a link to /dev/zero) where a mesh file is expected.
  e = test::error_of([&] { labels::load_mesh(dir); });
  EXPECT_NE(e.find("the mesh file is not a regular file"), std::string::npos) << e;
  // Inside out: every face reversed.
  e = test::error_of([&] { labels::load_mesh(put(dir, "inv.obj", tetra_obj(true))); });
  EXPECT_NE(e.find("inv.obj: the mesh is inside out"), std::string::npos) << e;
  // One face reversed: its three edges run the same way as in its neighbours (it was "no grasp
  // found: none of the pairs lies inside both friction cones").
  e = test::error_of([&] {
    labels::load_mesh(put(dir, "flip.obj",
                          "v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 0.1\n"
                          "f 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 4 3\n"));
  });
  EXPECT_NE(e.find("flip.obj: the faces are wound inconsistently: 3 of the 6 edges shared by two "
                   "faces run the same way in both"),
            std::string::npos)
      << e;
  // A face repeated 1000 times (in the same turning order, by other vertex indices too) is one
  // face: coincident triangles made collision queries take hours.
  std::string repeated = tetra_obj(false) + "v 0 0 0\n";
  for (int k = 0; k < 500; ++k) repeated += "f 1 3 2\nf 3 2 5\n";
  EXPECT_EQ(labels::load_mesh(put(dir, "rep.obj", repeated)).faces.rows(), 4);
  // A token of 1000 digits is quoted by its start and its length, not whole.
  std::string long_token = tetra_obj(false);
  long_token.insert(long_token.find("f "), "v 0 0 " + std::string(1000, '1') + "x\n");
  e = test::error_of([&] { labels::load_mesh(put(dir, "long.obj", long_token)); });
  EXPECT_NE(e.find("long.obj:5: vertex coordinate '1111"), std::string::npos) << e;
  EXPECT_NE(e.find("…' (1001 bytes) is not a finite number"), std::string::npos) << e;
  EXPECT_LT(e.size(), 200u) << e;
}

// Every reader of a whole user file (depth .npy, weights, HOGraspNet annotations, MANO region
// files, .npz archives) goes through fs::read_input_file or check_regular_file: a FIFO (which
// blocks forever), a link to /dev/zero (which never ends) and a folder are refused by name
// before anything is read, and a file above its limit by its size.
TEST(StrictFiles, WholeFileReadersRefuseFifosDevicesAndFolders) {
  const auto dir = test::scratch_dir("strict", "nonregular");
  const std::string fifo = dir + "/in.fifo", zero = dir + "/zero", folder = dir + "/folder";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  std::filesystem::create_symlink("/dev/zero", zero);
  std::filesystem::create_directories(folder);
  const std::vector<std::pair<std::string, std::function<void(const std::string&)>>> readers = {
      {"the .npy file", [](const std::string& p) { npy::read_npy(p); }},
      {"the .npz file", [](const std::string& p) { npy::read_npz(p); }},
      {"the safetensors file", [](const std::string& p) { safetensors::read_safetensors(p); }},
      {"the annotation file", [](const std::string& p) { data::read_hograspnet_frame(p); }},
      {"the region file", [](const std::string& p) { hand::read_region_file(p); }},
  };
  for (const auto& [what, read] : readers)
    for (const auto& path : {fifo, zero, folder})
      EXPECT_EQ(test::error_of([&] { read(path); }),
                path + ": " + what + " is not a regular file (a folder, device or FIFO?)")
          << what << " " << path;
  // Size before contents: a sparse 2 GB "annotation" is refused without reading it.
  const auto big = dir + "/big.json";
  { std::ofstream(big).put('{'); }
  std::filesystem::resize_file(big, std::uintmax_t{2} << 30);
  const auto e = test::error_of([&] { data::read_hograspnet_frame(big); });
  EXPECT_NE(e.find(big + ": the annotation file is 2147483648 bytes, above the limit of"),
            std::string::npos)
      << e;
}

TEST(StrictFiles, ManifestsListEachShardOnceInsideTheFolder) {
  const auto dir = test::scratch_dir("strict", "manifest");
  put(dir, "manifest.json",
      R"({"shards": [{"file": "shard-00000.h5"}, {"file": "shard-00000.h5"}]})");
  auto e = test::error_of([&] { data::Dataset(dir, "train"); });
  EXPECT_EQ(e, dir + "/manifest.json: shards[1]: file 'shard-00000.h5' is listed twice");
  put(dir, "manifest.json", R"({"shards": [{"file": "../elsewhere.h5"}]})");
  e = test::error_of([&] { data::Dataset(dir, "train"); });
  EXPECT_EQ(e, dir +
                   "/manifest.json: shards[0]: file '../elsewhere.h5' must be a file name "
                   "inside the dataset folder");
}

// An output folder that cannot be written to (/proc/self refuses new files even to root) is
// named with the file asked for, before a temporary is made: the message used to name the
// temporary (".overlay.png.staged.tmp.27399: cannot write PNG").
TEST(StrictFiles, UnwritableOutputFoldersAreNamedWithTheFileAskedFor) {
  auto e = test::error_of([] { fs::write_file_atomic("/proc/self/out.json", "{}"); });
  EXPECT_EQ(e.rfind("/proc/self/out.json: the output folder /proc/self is not writable", 0), 0u)
      << e;
  e = test::error_of([] {
    fs::write_files_together(
        "/proc/self", {{"a.json", [](const std::string& p) { fs::write_file_atomic(p, "{}"); }}});
  });
  EXPECT_EQ(e.rfind("/proc/self/a.json: the output folder /proc/self is not writable", 0), 0u) << e;
}

// A small synthetic dataset in `dir`: `samples` samples in shards of 2.
void synth_small(const std::string& dir, int64_t samples) {
  data::SynthOptions so;
  so.crop_size = 32;
  so.instances_per_family = 4;
  so.antipodal.num_points = 150;
  so.antipodal.approaches = 12;
  so.min_grasps = 1;
  data::SynthRunOptions run;
  run.samples = samples;
  run.shard_size = 2;
  run.quiet = true;
  data::run_synth(dir, so, run);
}

// A dataset folder holds the finished set and nothing beside it: a rerun with fewer samples
// removes the shards the new manifest does not list (only files named as shards are touched),
// and the temporaries of a killed writer (".<name>.tmp.<dead pid>") go when the next one starts.
TEST(StrictFiles, DatasetFoldersHoldOnlyTheFinishedSet) {
  const auto dir = test::scratch_dir("strict", "dataset_folder");
  synth_small(dir, 5);
  ASSERT_TRUE(std::filesystem::exists(dir + "/shard-00002.h5"));
  const pid_t child = fork();
  if (child == 0) _exit(0);
  int status = 0;
  ASSERT_EQ(waitpid(child, &status, 0), child);  // the pid now names no process
  const auto stale = dir + "/.manifest.json.tmp." + std::to_string(child);
  const auto notes = dir + "/notes.txt", other = dir + "/shard-extra.h5";
  for (const auto& p : {stale, notes, other}) std::ofstream(p) << "x";
  synth_small(dir, 2);
  EXPECT_EQ(data::Dataset(dir, "all").size(), 2);
  EXPECT_TRUE(std::filesystem::exists(dir + "/shard-00000.h5"));
  EXPECT_FALSE(std::filesystem::exists(dir + "/shard-00001.h5"));
  EXPECT_FALSE(std::filesystem::exists(dir + "/shard-00002.h5"));
  EXPECT_FALSE(std::filesystem::exists(stale));
  EXPECT_TRUE(std::filesystem::exists(notes));  // not ours
  EXPECT_TRUE(std::filesystem::exists(other));  // not a shard name
}

// A real two-shard dataset whose manifest is then edited: every claim it makes (schema,
// version, completeness, per-shard sample counts and first indices, field names) is checked
// against the shards themselves.
TEST(StrictFiles, ManifestClaimsAreCheckedAgainstTheShards) {
  const auto dir = test::scratch_dir("strict", "manifest_claims");
  synth_small(dir, 3);
  EXPECT_EQ(data::Dataset(dir, "all").size(), 3);
  const auto path = dir + "/manifest.json";
  const auto good = [&] {
    std::ifstream in(path);
    return nlohmann::json::parse(in);
  }();
  ASSERT_EQ(good["shards"].size(), 2u);  // 2 + 1 samples
  auto refused = [&](const std::function<void(nlohmann::json&)>& edit) {
    auto j = good;
    edit(j);
    std::ofstream(path) << j.dump();
    return test::error_of([&] { data::Dataset(dir, "all"); });
  };
  auto e = refused([](auto& j) { j["shards"][1]["samples"] = 1000; });
  EXPECT_EQ(e, path + ": shards[1]: declares 1000 samples but " + dir + "/shard-00001.h5 holds 1");
  e = refused([](auto& j) { j["shards"][1]["first_index"] = 5; });
  EXPECT_EQ(e, path +
                   ": shards[1]: first_index 5 does not follow the previous shards (expected 2): "
                   "a shard is missing or out of order");
  e = refused([](auto& j) { j["shards"][0]["samples"] = -1; });
  EXPECT_EQ(e, path + ": shards[0]: samples must be non-negative");
  e = refused([](auto& j) { j["shards"][0]["samples"] = 1.5; });
  EXPECT_EQ(e, path + ": shards[0]: field 'samples' must be an integer, got 1.5");
  e = refused([](auto& j) { j["version"] = 99; });
  EXPECT_NE(e.find("manifest.json: version 99 is not one this build reads (1 to "),
            std::string::npos)
      << e;
  e = refused([](auto& j) { j["complete"] = false; });
  EXPECT_NE(e.find("manifest.json: the dataset is incomplete (complete: false)"), std::string::npos)
      << e;
  e = refused([](auto& j) { j["sharts"] = j["shards"]; });
  EXPECT_NE(e.find("manifest.json: unknown field 'sharts'"), std::string::npos) << e;
  e = refused([](auto& j) { j["shards"][0]["checksum"] = 1; });
  EXPECT_EQ(e,
            path + ": shards[0]: unknown field 'checksum' (expected file, samples, first_index)");
  e = refused([](auto& j) { j["schema"] = "other"; });
  EXPECT_NE(e.find("schema is 'other'"), std::string::npos) << e;
  // Restored, it reads again.
  std::ofstream(path) << good.dump();
  EXPECT_EQ(data::Dataset(dir, "all").size(), 3);
}

// ASCII PLY values that are words, not numbers, are named as such (not "truncated"); a real
// end of data still is.
TEST(StrictFiles, AsciiPlyValuesAreNumbers) {
  const auto dir = test::scratch_dir("strict", "ply");
  auto ply = [&](const std::string& name, const std::string& v3) {
    return put(dir, name,
               "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
               "property float z\nelement face 4\nproperty list uchar int vertex_indices\n"
               "end_header\n0 0 0\n0.1 0 0\n0 0.1 0\n" +
                   v3 + "\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n");
  };
  EXPECT_EQ(labels::load_mesh(ply("ok.ply", "0 0 0.1")).faces.rows(), 4);
  auto e = test::error_of([&] { labels::load_mesh(ply("nan.ply", "0 nan 0.1")); });
  EXPECT_EQ(e, dir + "/nan.ply: ASCII PLY value 'nan' is not finite");
  e = test::error_of([&] { labels::load_mesh(ply("comma.ply", "0 0 0,1")); });
  EXPECT_EQ(e, dir + "/comma.ply: ASCII PLY value '0,1' is not a number");
  e = test::error_of([&] {
    labels::load_mesh(put(dir, "short.ply",
                          "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\n"
                          "property float y\nproperty float z\nend_header\n0 0 0\n0.1 0"));
  });
  EXPECT_NE(e.find("truncated ASCII PLY data"), std::string::npos) << e;
  // Face indices beyond int (a fuzzer's find: the cast was undefined), fractional or negative.
  for (const char* bad : {"3 0 2 777777777777777777777", "3 0 2 1.5", "3 0 -2 1"}) {
    e = test::error_of([&] {
      labels::load_mesh(put(dir, "index.ply",
                            "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n"
                            "property float y\nproperty float z\nelement face 1\n"
                            "property list uchar int vertex_indices\nend_header\n0 0 0\n"
                            "0.1 0 0\n0 0.1 0\n" +
                                std::string(bad) + "\n"));
    });
    EXPECT_NE(e.find("face 0: list value"), std::string::npos) << bad << ": " << e;
    EXPECT_NE(e.find("is not a vertex index"), std::string::npos) << bad << ": " << e;
  }
}

}  // namespace
}  // namespace hgf
