#include "data/shard.hpp"

#include <H5Cpp.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <regex>
#include <set>
#include <sstream>

#include "core/error.hpp"
#include "core/fs.hpp"
#include "core/json_io.hpp"
#include "core/names.hpp"
#include "data/rank_parts.hpp"
#include "hand/layout.hpp"

namespace hgf::data {

namespace {
constexpr NameTable<SplitTag, 3> kSplits = {
    {{"train", SplitTag::Train}, {"val", SplitTag::Val}, {"test", SplitTag::Test}}};
}  // namespace

const char* split_name(SplitTag s) {
  return name_of(s, kSplits);
}

SplitTag parse_split(const std::string& name) {
  return parse_name(name, kSplits, "split", "split");
}

void Sample::validate(const std::string& where, int S) const {
  const std::string w = where + ": sample " + std::to_string(index);
  check(class_id >= 1 && class_id <= 33, w, "class_id must be a GRASP id in 1..33");
  check(hand_vertices.size() == static_cast<size_t>(hand::kNumVerts) * 3, w,
        "hand_vertices must hold 778 x 3 values");
  check(contact.size() == static_cast<size_t>(hand::kNumVerts), w, "contact must hold 778 values");
  for (float c : contact) check(c >= 0 && c <= 1, w, "contact values must lie in [0, 1]");
  check(T_wrist_grasp.size() == grasp_width.size() && grasp_width.size() == grasp_regions.size(), w,
        "T_wrist_grasp, grasp_width and grasp_regions must have one entry per grasp");
  const size_t px = static_cast<size_t>(S) * static_cast<size_t>(S);
  check(rgb.size() == px * 3 && depth.size() == px && mask.size() == px, w,
        "rgb, depth and mask must be crop_size x crop_size (x3 for rgb)");
  check(T_cam_wrist.allFinite() && T_wrist_obj.allFinite() && K.allFinite(), w,
        "poses and intrinsics must be finite");
  check(estimate.T_cam_wrist.allFinite(), w, "estimate.T_cam_wrist must be finite");
  for (double x : estimate.hand_pose)
    check(std::isfinite(x), w, "estimate.hand_pose must be finite");
  for (double x : estimate.hand_shape)
    check(std::isfinite(x), w, "estimate.hand_shape must be finite");
  for (const auto& T : T_wrist_grasp) check(T.allFinite(), w, "grasp poses must be finite");
  const double kind = object_shape[0];
  check(kind == -1 || (kind == std::floor(kind) && kind >= 0 && kind <= 4), w,
        "object_shape[0] must be -1 or a primitive kind 0..4");
  for (int k = 1; k < 4; ++k)
    check(std::isfinite(object_shape[static_cast<size_t>(k)]) &&
              object_shape[static_cast<size_t>(k)] >= 0,
          w, "object_shape dimensions must be finite and non-negative");
}

namespace {

std::mutex& hdf5_mutex() {
  // The Debian HDF5 build is not thread-safe; every call into it goes through this lock.
  static std::mutex m;
  return m;
}

template <class T>
const H5::PredType& h5type();
template <>
const H5::PredType& h5type<double>() {
  return H5::PredType::NATIVE_DOUBLE;
}
template <>
const H5::PredType& h5type<float>() {
  return H5::PredType::NATIVE_FLOAT;
}
template <>
const H5::PredType& h5type<uint8_t>() {
  return H5::PredType::NATIVE_UINT8;
}
template <>
const H5::PredType& h5type<int32_t>() {
  return H5::PredType::NATIVE_INT32;
}
template <>
const H5::PredType& h5type<int64_t>() {
  return H5::PredType::NATIVE_INT64;
}

template <class T>
void write_ds(H5::H5File& f, const std::string& name, const std::vector<T>& data,
              std::vector<hsize_t> dims, bool compress = false) {
  H5::DataSpace space(static_cast<int>(dims.size()), dims.data());
  H5::DSetCreatPropList plist;
  // No modification times in object headers: the same samples give a byte-identical file.
  H5Pset_obj_track_times(plist.getId(), false);
  if (dims[0] > 0) {
    // Every dataset is chunked and each chunk carries a Fletcher-32 checksum, which HDF5 checks
    // on every read: a flipped bit is an error naming the shard and the sample, not a silently
    // different pose. Images: one sample per chunk (random access reads exactly one); the rest:
    // rows in chunks of about 64 KiB.
    std::vector<hsize_t> chunk = dims;
    hsize_t row_bytes = sizeof(T);
    for (size_t k = 1; k < dims.size(); ++k) row_bytes *= dims[k];
    chunk[0] = compress ? 1 : std::clamp<hsize_t>(65536 / row_bytes, 1, dims[0]);
    plist.setChunk(static_cast<int>(chunk.size()), chunk.data());
    if (compress) {
      plist.setShuffle();
      plist.setDeflate(1);
    }
    plist.setFletcher32();
  }
  H5::DataSet ds = f.createDataSet(name, h5type<T>(), space, plist);
  if (!data.empty()) ds.write(data.data(), h5type<T>());
}

void write_attr(H5::H5File& f, const std::string& name, const std::string& value) {
  H5::StrType t(H5::PredType::C_S1, std::max<size_t>(1, value.size()));
  H5::Attribute a = f.createAttribute(name, t, H5::DataSpace(H5S_SCALAR));
  a.write(t, value);
}
void write_attr(H5::H5File& f, const std::string& name, int64_t value) {
  H5::Attribute a = f.createAttribute(name, H5::PredType::NATIVE_INT64, H5::DataSpace(H5S_SCALAR));
  a.write(H5::PredType::NATIVE_INT64, &value);
}

// Builds an HDF5 file in memory (core driver, no backing store) and returns its bytes, which the
// caller writes with fs::write_file_atomic. libhdf5 1.10 crashes in H5Fclose after a failed disk
// write (found with a file-size limit simulating a full disk), so HDF5 never writes to disk here:
// a full disk is our writer's clear error instead. Call with hdf5_mutex() held.
std::string hdf5_image(const std::string& path, const std::function<void(H5::H5File&)>& fill) {
  try {
    H5::Exception::dontPrint();
    H5::FileAccPropList fapl;
    H5Pset_fapl_core(fapl.getId(), size_t{1} << 20, false);
    static uint64_t counter = 0;
    H5::H5File f("hgf-memory-" + std::to_string(++counter) + ".h5", H5F_ACC_TRUNC,
                 H5::FileCreatPropList::DEFAULT, fapl);
    fill(f);
    f.flush(H5F_SCOPE_GLOBAL);
    const ssize_t n = H5Fget_file_image(f.getId(), nullptr, 0);
    check(n > 0, path, "HDF5 could not produce the file image");
    std::string bytes(static_cast<size_t>(n), '\0');
    check(H5Fget_file_image(f.getId(), bytes.data(), bytes.size()) == n, path,
          "HDF5 could not produce the file image");
    f.close();
    return bytes;
  } catch (const H5::Exception& e) {
    throw Error(path + ": HDF5 write failed: " + e.getDetailMsg());
  }
}

template <class M>
void append(std::vector<double>& out, const M& m) {
  for (int r = 0; r < m.rows(); ++r)
    for (int c = 0; c < m.cols(); ++c) out.push_back(m(r, c));  // row-major, as numpy
}

// Per-sample datasets: name, element count per sample, per-sample dims.
struct Field {
  const char* name;
  std::vector<hsize_t> dims;
};

}  // namespace

void write_shard(const std::string& path, const std::vector<Sample>& samples,
                 const ShardInfo& info) {
  for (const auto& s : samples) s.validate(path, info.crop_size);
  const hsize_t N = samples.size();
  const hsize_t S = static_cast<hsize_t>(info.crop_size);
  std::vector<int64_t> index, offset{0};
  std::vector<uint8_t> split, mirrored, rgb, mask;
  std::vector<int32_t> class_id, family, instance, image_size, regions;
  std::vector<double> pose, shape, T_cam_wrist, T_wrist_obj, K, crop, T_grasp, width, obj_shape;
  std::vector<double> est_pose, est_shape, est_T_cam_wrist;
  std::vector<float> verts, contact, pen, depth;
  for (const auto& s : samples) {
    index.push_back(s.index);
    split.push_back(static_cast<uint8_t>(s.split));
    mirrored.push_back(s.mirrored ? 1 : 0);
    class_id.push_back(s.class_id);
    family.push_back(s.object_family);
    instance.push_back(s.object_instance);
    obj_shape.insert(obj_shape.end(), s.object_shape.begin(), s.object_shape.end());
    pose.insert(pose.end(), s.hand_pose.begin(), s.hand_pose.end());
    shape.insert(shape.end(), s.hand_shape.begin(), s.hand_shape.end());
    append(T_cam_wrist, s.T_cam_wrist);
    est_pose.insert(est_pose.end(), s.estimate.hand_pose.begin(), s.estimate.hand_pose.end());
    est_shape.insert(est_shape.end(), s.estimate.hand_shape.begin(), s.estimate.hand_shape.end());
    append(est_T_cam_wrist, s.estimate.T_cam_wrist);
    append(T_wrist_obj, s.T_wrist_obj);
    append(K, s.K);
    verts.insert(verts.end(), s.hand_vertices.begin(), s.hand_vertices.end());
    contact.insert(contact.end(), s.contact.begin(), s.contact.end());
    pen.insert(pen.end(), s.penetration.begin(), s.penetration.end());
    image_size.insert(image_size.end(), s.image_size.begin(), s.image_size.end());
    crop.insert(crop.end(), s.crop_box.begin(), s.crop_box.end());
    rgb.insert(rgb.end(), s.rgb.begin(), s.rgb.end());
    depth.insert(depth.end(), s.depth.begin(), s.depth.end());
    mask.insert(mask.end(), s.mask.begin(), s.mask.end());
    for (int64_t g = 0; g < s.num_grasps(); ++g) {
      append(T_grasp, s.T_wrist_grasp[static_cast<size_t>(g)]);
      width.push_back(s.grasp_width[static_cast<size_t>(g)]);
      regions.push_back(s.grasp_regions[static_cast<size_t>(g)][0]);
      regions.push_back(s.grasp_regions[static_cast<size_t>(g)][1]);
    }
    offset.push_back(offset.back() + s.num_grasps());
  }
  const hsize_t G = static_cast<hsize_t>(offset.back());
  std::string bytes;
  {
    std::lock_guard<std::mutex> lock(hdf5_mutex());
    bytes = hdf5_image(path, [&](H5::H5File& f) {
      write_attr(f, "schema", kShardSchema);
      write_attr(f, "version", kShardVersion);
      write_attr(f, "source", info.source);
      write_attr(f, "crop_size", info.crop_size);
      write_attr(f, "options", info.options_json);
      if (!info.resume.empty()) write_attr(f, "resume", info.resume);
      write_attr(f, "quaternion_order", "wxyz (not stored; poses are 4x4 matrices)");
      write_attr(f, "units", "metres, radians; pixels for K and crop_box");
      write_ds(f, "index", index, {N});
      write_ds(f, "split", split, {N});
      write_ds(f, "mirrored", mirrored, {N});
      write_ds(f, "class_id", class_id, {N});
      write_ds(f, "object_family", family, {N});
      write_ds(f, "object_instance", instance, {N});
      write_ds(f, "object_shape", obj_shape, {N, 4});
      write_ds(f, "hand_pose", pose, {N, 45});
      write_ds(f, "hand_shape", shape, {N, 10});
      write_ds(f, "T_cam_wrist", T_cam_wrist, {N, 4, 4});
      write_ds(f, "estimate_hand_pose", est_pose, {N, 45});
      write_ds(f, "estimate_hand_shape", est_shape, {N, 10});
      write_ds(f, "estimate_T_cam_wrist", est_T_cam_wrist, {N, 4, 4});
      write_ds(f, "T_wrist_obj", T_wrist_obj, {N, 4, 4});
      write_ds(f, "hand_vertices", verts, {N, hsize_t{hand::kNumVerts}, 3});
      write_ds(f, "contact", contact, {N, hsize_t{hand::kNumVerts}});
      write_ds(f, "penetration", pen, {N, 2});
      write_ds(f, "K", K, {N, 3, 3});
      write_ds(f, "image_size", image_size, {N, 2});
      write_ds(f, "crop_box", crop, {N, 3});
      write_ds(f, "rgb", rgb, {N, S, S, 3}, true);
      write_ds(f, "depth", depth, {N, S, S}, true);
      write_ds(f, "mask", mask, {N, S, S}, true);
      write_ds(f, "grasp_offset", offset, {N + 1});
      write_ds(f, "T_wrist_grasp", T_grasp, {G, 4, 4});
      write_ds(f, "grasp_width", width, {G});
      write_ds(f, "grasp_regions", regions, {G, 2});
    });
  }
  fs::write_file_atomic(path, bytes);
}

// ------------------------------------------------------------------------------------------
struct ShardReader::Impl {
  std::string path;
  ShardInfo info;
  bool has_object_shape = false;  // version 2
  bool has_estimate = false;      // version 3
  H5::H5File file;
  int64_t n = 0, num_grasps = 0;
  std::map<std::string, H5::DataSet> ds;
  std::vector<int64_t> offset;
  std::vector<uint8_t> split;
  std::vector<int32_t> class_id;
  std::vector<int32_t> object_family, object_instance;
  std::vector<double> object_shape;  // N x 4; empty before version 2

  [[noreturn]] void fail(const std::string& what) const { throw Error(path + ": " + what); }

  std::vector<hsize_t> dims(const std::string& name) const {
    const auto space = ds.at(name).getSpace();
    std::vector<hsize_t> d(static_cast<size_t>(space.getSimpleExtentNdims()));
    space.getSimpleExtentDims(d.data());
    return d;
  }

  void expect(const std::string& name, std::vector<hsize_t> want, H5T_class_t cls, size_t size) {
    H5::DataSet d;
    try {
      d = file.openDataSet(name);
    } catch (const H5::Exception&) {
      fail("dataset '" + name + "' is missing (not a hograspflow shard, or an older schema)");
    }
    ds[name] = d;
    const auto got = dims(name);
    auto fmt = [](const std::vector<hsize_t>& v) {
      std::ostringstream s;
      s << "[";
      for (size_t i = 0; i < v.size(); ++i) s << (i ? ", " : "") << v[i];
      s << "]";
      return s.str();
    };
    if (got != want)
      fail("dataset '" + name + "' has shape " + fmt(got) + ", expected " + fmt(want));
    const auto t = d.getDataType();
    if (t.getClass() != cls || t.getSize() != size)
      fail("dataset '" + name + "' has an unexpected element type");
  }

  template <class T>
  std::vector<T> read_rows(const std::string& name, hsize_t row, hsize_t count) const {
    const H5::DataSet& d = ds.at(name);
    auto file_space = d.getSpace();
    std::vector<hsize_t> full = dims(name);
    std::vector<hsize_t> off(full.size(), 0), cnt = full;
    off[0] = row;
    cnt[0] = count;
    size_t elems = 1;
    for (auto c : cnt) elems *= c;
    std::vector<T> out(elems);
    if (elems == 0) return out;
    file_space.selectHyperslab(H5S_SELECT_SET, cnt.data(), off.data());
    H5::DataSpace mem(static_cast<int>(cnt.size()), cnt.data());
    try {
      d.read(out.data(), h5type<T>(), mem, file_space);
    } catch (const H5::Exception& e) {
      // The chunk's Fletcher-32 checksum, its deflate stream or the file's structure failed:
      // the library says only "H5Dread failed", so the dataset is named here.
      const std::string rows =
          count == 1 ? "row " + std::to_string(row)
                     : "rows " + std::to_string(row) + " to " + std::to_string(row + count - 1);
      fail("dataset '" + name + "', " + rows +
           ": cannot be read, a checksum or the compression fails (corrupt file; " +
           e.getDetailMsg() + ")");
    }
    return out;
  }

  std::string read_str_attr(const std::string& name) {
    if (!file.attrExists(name))
      fail("attribute '" + name + "' is missing (not a hograspflow shard)");
    H5::Attribute a = file.openAttribute(name);
    std::string v;
    a.read(a.getStrType(), v);
    return v;
  }
  int64_t read_int_attr(const std::string& name) {
    if (!file.attrExists(name))
      fail("attribute '" + name + "' is missing (not a hograspflow shard)");
    H5::Attribute a = file.openAttribute(name);
    int64_t v = 0;
    a.read(H5::PredType::NATIVE_INT64, &v);
    return v;
  }
};

ShardReader::ShardReader(const std::string& path) : impl_(std::make_unique<Impl>()) {
  auto& m = *impl_;
  m.path = path;
  fs::check_regular_file(path, "the shard file");
  std::lock_guard<std::mutex> lock(hdf5_mutex());
  try {
    H5::Exception::dontPrint();
    if (!H5::H5File::isHdf5(path)) m.fail("not an HDF5 file (truncated or corrupt?)");
    m.file = H5::H5File(path, H5F_ACC_RDONLY);
    const std::string schema = m.read_str_attr("schema");
    if (schema != kShardSchema)
      m.fail("attribute 'schema' is '" + schema + "', expected '" + kShardSchema + "'");
    const int64_t version = m.read_int_attr("version");
    if (version < 1 || version > kShardVersion)
      m.fail("schema version " + std::to_string(version) + " is not supported (this build reads " +
             "1 to " + std::to_string(kShardVersion) + ")");
    m.has_object_shape = version >= 2;
    m.has_estimate = version >= 3;
    m.info.source = m.read_str_attr("source");
    m.info.crop_size = static_cast<int>(m.read_int_attr("crop_size"));
    m.info.options_json = m.read_str_attr("options");
    if (m.file.attrExists("resume")) m.info.resume = m.read_str_attr("resume");
    if (m.info.crop_size <= 0 || m.info.crop_size > 4096)
      m.fail("attribute 'crop_size' is out of range");
    m.ds["index"] = m.file.openDataSet("index");
    const hsize_t N = m.dims("index").at(0);
    m.n = static_cast<int64_t>(N);
    const hsize_t S = static_cast<hsize_t>(m.info.crop_size);
    const auto I = H5T_INTEGER, F = H5T_FLOAT;
    m.expect("index", {N}, I, 8);
    m.expect("split", {N}, I, 1);
    m.expect("mirrored", {N}, I, 1);
    m.expect("class_id", {N}, I, 4);
    m.expect("object_family", {N}, I, 4);
    m.expect("object_instance", {N}, I, 4);
    if (m.has_object_shape) m.expect("object_shape", {N, 4}, F, 8);
    m.expect("hand_pose", {N, 45}, F, 8);
    m.expect("hand_shape", {N, 10}, F, 8);
    m.expect("T_cam_wrist", {N, 4, 4}, F, 8);
    if (m.has_estimate) {
      m.expect("estimate_hand_pose", {N, 45}, F, 8);
      m.expect("estimate_hand_shape", {N, 10}, F, 8);
      m.expect("estimate_T_cam_wrist", {N, 4, 4}, F, 8);
    }
    m.expect("T_wrist_obj", {N, 4, 4}, F, 8);
    m.expect("hand_vertices", {N, hsize_t{hand::kNumVerts}, 3}, F, 4);
    m.expect("contact", {N, hsize_t{hand::kNumVerts}}, F, 4);
    m.expect("penetration", {N, 2}, F, 4);
    m.expect("K", {N, 3, 3}, F, 8);
    m.expect("image_size", {N, 2}, I, 4);
    m.expect("crop_box", {N, 3}, F, 8);
    m.expect("rgb", {N, S, S, 3}, I, 1);
    m.expect("depth", {N, S, S}, F, 4);
    m.expect("mask", {N, S, S}, I, 1);
    m.expect("grasp_offset", {N + 1}, I, 8);
    m.offset = m.read_rows<int64_t>("grasp_offset", 0, N + 1);
    for (size_t i = 0; i + 1 < m.offset.size(); ++i)
      if (m.offset[i + 1] < m.offset[i] || m.offset[0] != 0)
        m.fail("dataset 'grasp_offset' is not non-decreasing from 0");
    const hsize_t G = static_cast<hsize_t>(m.offset.back());
    m.num_grasps = m.offset.back();
    m.expect("T_wrist_grasp", {G, 4, 4}, F, 8);
    m.expect("grasp_width", {G}, F, 8);
    m.expect("grasp_regions", {G, 2}, I, 4);
    m.split = m.read_rows<uint8_t>("split", 0, N);
    m.class_id = m.read_rows<int32_t>("class_id", 0, N);
    m.object_family = m.read_rows<int32_t>("object_family", 0, N);
    m.object_instance = m.read_rows<int32_t>("object_instance", 0, N);
    if (m.has_object_shape) m.object_shape = m.read_rows<double>("object_shape", 0, N);
    // A foreign writer's NaN would break the ordering object sets rely on (data/objects.hpp).
    for (size_t r = 0; r < m.object_shape.size(); r += 4) {
      const double kind = m.object_shape[r];
      if (!(kind == -1 || (kind == std::floor(kind) && kind >= 0 && kind <= 4)))
        m.fail("dataset 'object_shape', row " + std::to_string(r / 4) +
               ": the kind must be -1 or a primitive kind 0..4");
      for (size_t k = 1; k < 4; ++k)
        if (!(std::isfinite(m.object_shape[r + k]) && m.object_shape[r + k] >= 0))
          m.fail("dataset 'object_shape', row " + std::to_string(r / 4) +
                 ": dimensions must be finite and non-negative");
    }
    for (auto s : m.split)
      if (s > 2) m.fail("dataset 'split' holds a value outside 0..2");
    for (auto c : m.class_id)
      if (c < 1 || c > 33) m.fail("dataset 'class_id' holds a value outside 1..33");
  } catch (const H5::Exception& e) {
    m.fail("cannot read HDF5 shard (truncated or corrupt?): " + e.getDetailMsg());
  }
}

ShardReader::~ShardReader() {
  std::lock_guard<std::mutex> lock(hdf5_mutex());
  impl_.reset();
}

int64_t ShardReader::size() const {
  return impl_->n;
}
const ShardInfo& ShardReader::info() const {
  return impl_->info;
}
const std::string& ShardReader::path() const {
  return impl_->path;
}
SplitTag ShardReader::split(int64_t i) const {
  return static_cast<SplitTag>(impl_->split.at(static_cast<size_t>(i)));
}
int ShardReader::class_id(int64_t i) const {
  return impl_->class_id.at(static_cast<size_t>(i));
}
int ShardReader::object_instance(int64_t i) const {
  return impl_->object_instance.at(static_cast<size_t>(i));
}
ObjectId ShardReader::object_id(int64_t i) const {
  const auto r = static_cast<size_t>(i);
  ObjectId id;
  id.family = impl_->object_family.at(r);
  if (!impl_->object_shape.empty())
    std::copy_n(impl_->object_shape.begin() + static_cast<std::ptrdiff_t>(4 * r), 4,
                id.shape.begin());
  else  // before version 2: no shape; the instance id tells objects apart within the dataset
    id.shape = {ObjectId::kNoShape, static_cast<double>(impl_->object_instance.at(r)), 0, 0};
  return id;
}

namespace {
template <class M>
void fill(M& m, const std::vector<double>& v, size_t at = 0) {
  for (int r = 0; r < m.rows(); ++r)
    for (int c = 0; c < m.cols(); ++c) m(r, c) = v[at++];
}
}  // namespace

Sample ShardReader::read(int64_t i) const {
  const auto& m = *impl_;
  check(
      i >= 0 && i < m.n, m.path,
      "sample " + std::to_string(i) + " is out of range (shard holds " + std::to_string(m.n) + ")");
  std::lock_guard<std::mutex> lock(hdf5_mutex());
  Sample s;
  try {
    const hsize_t r = static_cast<hsize_t>(i);
    s.index = m.read_rows<int64_t>("index", r, 1)[0];
    s.split = static_cast<SplitTag>(m.split[r]);
    s.mirrored = m.read_rows<uint8_t>("mirrored", r, 1)[0] != 0;
    s.class_id = m.class_id[r];
    s.object_family = m.read_rows<int32_t>("object_family", r, 1)[0];
    s.object_instance = m.read_rows<int32_t>("object_instance", r, 1)[0];
    if (m.has_object_shape) {
      const auto os = m.read_rows<double>("object_shape", r, 1);
      std::copy(os.begin(), os.end(), s.object_shape.begin());
    }
    const auto pose = m.read_rows<double>("hand_pose", r, 1);
    std::copy(pose.begin(), pose.end(), s.hand_pose.begin());
    const auto shape = m.read_rows<double>("hand_shape", r, 1);
    std::copy(shape.begin(), shape.end(), s.hand_shape.begin());
    fill(s.T_cam_wrist, m.read_rows<double>("T_cam_wrist", r, 1));
    if (m.has_estimate) {
      const auto ep = m.read_rows<double>("estimate_hand_pose", r, 1);
      std::copy(ep.begin(), ep.end(), s.estimate.hand_pose.begin());
      const auto es = m.read_rows<double>("estimate_hand_shape", r, 1);
      std::copy(es.begin(), es.end(), s.estimate.hand_shape.begin());
      fill(s.estimate.T_cam_wrist, m.read_rows<double>("estimate_T_cam_wrist", r, 1));
    } else {
      s.estimate = {s.hand_pose, s.hand_shape, s.T_cam_wrist};  // before version 3: exact hands
    }
    fill(s.T_wrist_obj, m.read_rows<double>("T_wrist_obj", r, 1));
    fill(s.K, m.read_rows<double>("K", r, 1));
    s.hand_vertices = m.read_rows<float>("hand_vertices", r, 1);
    s.contact = m.read_rows<float>("contact", r, 1);
    const auto pen = m.read_rows<float>("penetration", r, 1);
    s.penetration = {pen[0], pen[1]};
    const auto sz = m.read_rows<int32_t>("image_size", r, 1);
    s.image_size = {sz[0], sz[1]};
    const auto crop = m.read_rows<double>("crop_box", r, 1);
    s.crop_box = {crop[0], crop[1], crop[2]};
    s.rgb = m.read_rows<uint8_t>("rgb", r, 1);
    s.depth = m.read_rows<float>("depth", r, 1);
    s.mask = m.read_rows<uint8_t>("mask", r, 1);
    const hsize_t g0 = static_cast<hsize_t>(m.offset[r]),
                  ng = static_cast<hsize_t>(m.offset[r + 1]) - g0;
    const auto T = m.read_rows<double>("T_wrist_grasp", g0, ng);
    const auto w = m.read_rows<double>("grasp_width", g0, ng);
    const auto reg = m.read_rows<int32_t>("grasp_regions", g0, ng);
    for (hsize_t g = 0; g < ng; ++g) {
      Eigen::Matrix4d Tg;
      fill(Tg, T, static_cast<size_t>(16 * g));
      s.T_wrist_grasp.push_back(Tg);
      s.grasp_width.push_back(w[g]);
      s.grasp_regions.push_back({reg[2 * g], reg[2 * g + 1]});
    }
  } catch (const H5::Exception& e) {
    throw Error(m.path + ": cannot read sample " + std::to_string(i) + ": " + e.getDetailMsg());
  }
  return s;
}

// ------------------------------------------------------------------------------------------
Dataset::Dataset(const std::string& dir, const std::string& split) : dir_(dir) {
  namespace sfs = std::filesystem;
  check(sfs::is_directory(dir), dir, "dataset folder does not exist");
  std::vector<std::string> files;
  // What the manifest says of each shard, checked against the shard itself below.
  std::vector<std::optional<int64_t>> declared_samples, declared_first;
  const auto manifest = sfs::path(dir) / "manifest.json";
  if (sfs::exists(manifest)) {
    const std::string mpath = manifest.string();
    const auto j = read_json_file(mpath, "the dataset manifest");
    JsonFields top(j, mpath, "the dataset manifest");
    std::string schema = kShardSchema, source;
    int version = kShardVersion;
    bool complete = true;  // absent in manifests older than resumable runs
    top.get("schema", schema).get("version", version).get("source", source);
    top.get("complete", complete);
    check(schema == kShardSchema, mpath,
          "schema is '" + schema + "', expected '" + std::string(kShardSchema) + "'");
    check(version >= 1 && version <= kShardVersion, mpath,
          "version " + std::to_string(version) + " is not one this build reads (1 to " +
              std::to_string(kShardVersion) + ")");
    check(complete, mpath,
          "the dataset is incomplete (complete: false): its writer was stopped; run the same "
          "synth / label-hograspnet command again to finish it");
    if (top.has("options"))
      check(top.raw("options").is_object(), mpath, "field 'options' must be an object");
    check(top.has("shards") && top.raw("shards").is_array(), mpath, "missing the 'shards' list");
    top.finish();
    std::set<std::string> seen;
    for (const auto& s : j.at("shards")) {
      const auto where = mpath + ": shards[" + std::to_string(seen.size()) + "]";
      JsonFields e(s, where, "a shard entry");
      std::string name;
      std::optional<int64_t> samples, first;
      check(e.has("file"), where, "missing field 'file'");
      e.get("file", name);
      if (e.has("samples")) e.get("samples", samples.emplace());
      if (e.has("first_index")) e.get("first_index", first.emplace());
      e.finish();
      // A shard is a plain file name inside the dataset folder: no folders, no "..", no
      // absolute path, and each one once (twice would count its samples twice).
      check(!name.empty() && name.find('/') == std::string::npos &&
                name.find('\\') == std::string::npos && name != "." && name != "..",
            where, "file '" + name + "' must be a file name inside the dataset folder");
      check(seen.insert(name).second, where, "file '" + name + "' is listed twice");
      check(!samples || *samples >= 0, where, "samples must be non-negative");
      check(!first || *first >= 0, where, "first_index must be non-negative");
      files.push_back((sfs::path(dir) / name).string());
      declared_samples.push_back(samples);
      declared_first.push_back(first);
    }
  } else {
    for (const auto& e : sfs::directory_iterator(dir)) {
      // A parallel synth run writes its manifest when its last rank finishes: until then its
      // shards are not a dataset (read as one, they would be a silent subset).
      check(!is_rank_part_name(e.path().filename().string()), dir,
            "is a parallel run (synth or label-hograspnet) that has not finished (" +
                e.path().filename().string() +
                " but no manifest.json): run the missing ranks, or any rank again, to complete "
                "it");
      if (e.path().extension() == ".h5") files.push_back(e.path().string());
    }
    std::sort(files.begin(), files.end());
  }
  check(!files.empty(), dir, "no shards found (expected manifest.json or *.h5 files)");
  const bool all = split == "all";
  const SplitTag want = all ? SplitTag::Train : parse_split(split);
  int64_t next_first = 0;  // shards hold consecutive sample indices in the manifest's order
  for (size_t k = 0; k < files.size(); ++k) {
    const auto& f = files[k];
    auto r = std::make_shared<ShardReader>(f);
    if (!shards_.empty())
      check(r->info().crop_size == shards_.front()->info().crop_size, f,
            "crop_size differs from the dataset's other shards");
    if (k < declared_samples.size()) {
      const auto where = manifest.string() + ": shards[" + std::to_string(k) + "]";
      check(!declared_samples[k] || *declared_samples[k] == r->size(), where,
            "declares " + std::to_string(declared_samples[k].value_or(0)) + " samples but " + f +
                " holds " + std::to_string(r->size()));
      check(!declared_first[k] || *declared_first[k] == next_first, where,
            "first_index " + std::to_string(declared_first[k].value_or(0)) +
                " does not follow the previous shards (expected " + std::to_string(next_first) +
                "): a shard is missing or out of order");
    }
    next_first += r->size();
    const auto shard = static_cast<int32_t>(shards_.size());
    for (int64_t i = 0; i < r->size(); ++i)
      if (all || r->split(i) == want) {
        rows_.push_back({shard, i});
        class_ids_.push_back(r->class_id(i));
      }
    shards_.push_back(std::move(r));
  }
}

std::pair<const ShardReader*, int64_t> Dataset::at(int64_t i) const {
  check(i >= 0 && i < size(), dir_,
        "sample " + std::to_string(i) + " is out of range (" + std::to_string(size()) +
            " in this split)");
  const auto& [k, row] = rows_[static_cast<size_t>(i)];
  return {shards_[static_cast<size_t>(k)].get(), row};
}

Sample Dataset::get(int64_t i) const {
  const auto [shard, row] = at(i);
  return shard->read(row);
}

std::pair<std::string, int64_t> Dataset::location(int64_t i) const {
  check(i >= 0 && i < size(), dir_, "sample " + std::to_string(i) + " is out of range");
  const auto& [k, row] = rows_[static_cast<size_t>(i)];
  return {std::filesystem::path(shards_[static_cast<size_t>(k)]->path()).filename().string(), row};
}

std::vector<std::string> Dataset::shard_files() const {
  std::vector<std::string> out;
  for (const auto& s : shards_) out.push_back(std::filesystem::path(s->path()).filename().string());
  return out;
}

std::string Dataset::source() const {
  return shards_.empty() ? std::string("synth") : shards_.front()->info().source;
}

void write_feature_shard(const std::string& path, const std::vector<float>& tokens, int64_t N,
                         int64_t P, int64_t C, const std::string& key) {
  check(static_cast<int64_t>(tokens.size()) == N * P * C, path,
        "feature buffer does not match N x P x C");
  std::string bytes;
  {
    std::lock_guard<std::mutex> lock(hdf5_mutex());
    bytes = hdf5_image(path, [&](H5::H5File& f) {
      write_attr(f, "schema", "hograspflow-features");
      write_attr(f, "version", 1);  // the feature-cache format, unchanged
      write_attr(f, "key", key);
      write_ds(f, "tokens", tokens,
               {static_cast<hsize_t>(N), static_cast<hsize_t>(P), static_cast<hsize_t>(C)}, true);
    });
  }
  fs::write_file_atomic(path, bytes);
}

struct FeatureShard::Impl {
  H5::H5File file;
  H5::DataSet ds;
};

FeatureShard::FeatureShard(const std::string& path) : impl_(std::make_unique<Impl>()) {
  check(std::filesystem::is_regular_file(path), path,
        "feature file does not exist (run `hograspflow features`)");
  std::lock_guard<std::mutex> lock(hdf5_mutex());
  try {
    H5::Exception::dontPrint();
    check(H5::H5File::isHdf5(path), path, "not an HDF5 file (truncated or corrupt?)");
    impl_->file = H5::H5File(path, H5F_ACC_RDONLY);
    auto str_attr = [&](const char* name) {
      check(impl_->file.attrExists(name), path, std::string("attribute '") + name + "' is missing");
      H5::Attribute a = impl_->file.openAttribute(name);
      std::string v;
      a.read(a.getStrType(), v);
      return v;
    };
    check(str_attr("schema") == "hograspflow-features", path, "not a hograspflow feature file");
    key_ = str_attr("key");
    impl_->ds = impl_->file.openDataSet("tokens");
    const auto space = impl_->ds.getSpace();
    check(space.getSimpleExtentNdims() == 3, path, "dataset 'tokens' must be [N, P, C]");
    hsize_t d[3];
    space.getSimpleExtentDims(d);
    n_ = static_cast<int64_t>(d[0]);
    p_ = static_cast<int64_t>(d[1]);
    c_ = static_cast<int64_t>(d[2]);
    const auto t = impl_->ds.getDataType();
    check(t.getClass() == H5T_FLOAT && t.getSize() == 4, path, "dataset 'tokens' must be float32");
  } catch (const H5::Exception& e) {
    throw Error(path + ": cannot read feature file (truncated or corrupt?): " + e.getDetailMsg());
  }
}

FeatureShard::~FeatureShard() {
  std::lock_guard<std::mutex> lock(hdf5_mutex());
  impl_.reset();
}

std::vector<float> FeatureShard::read(int64_t row) const {
  check(row >= 0 && row < n_, "FeatureShard", "row out of range");
  std::lock_guard<std::mutex> lock(hdf5_mutex());
  std::vector<float> out(static_cast<size_t>(p_ * c_));
  auto fsp = impl_->ds.getSpace();
  const hsize_t off[3] = {static_cast<hsize_t>(row), 0, 0},
                cnt[3] = {1, static_cast<hsize_t>(p_), static_cast<hsize_t>(c_)};
  fsp.selectHyperslab(H5S_SELECT_SET, cnt, off);
  H5::DataSpace mem(3, cnt);
  impl_->ds.read(out.data(), H5::PredType::NATIVE_FLOAT, mem, fsp);
  return out;
}

int Dataset::class_id(int64_t i) const {
  return class_ids_.at(static_cast<size_t>(i));
}
ObjectId Dataset::object_id(int64_t i) const {
  const auto [shard, row] = at(i);
  return shard->object_id(row);
}
int Dataset::object_instance(int64_t i) const {
  const auto [shard, row] = at(i);
  return shard->object_instance(row);
}
int Dataset::crop_size() const {
  return shards_.front()->info().crop_size;
}

ShardSetWriter::ShardSetWriter(std::string dir, std::string source, nlohmann::json options)
    : dir_(std::move(dir)), source_(std::move(source)), options_(std::move(options)) {
  // Temporaries a killed writer left (ours only: ".<name>.tmp.<dead pid>").
  fs::clean_stale_temporaries(dir_);
}

std::string ShardSetWriter::shard_name(int64_t k) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "shard-%05lld.h5", static_cast<long long>(k));
  return buf;
}

std::string ShardSetWriter::next_path() const {
  return (std::filesystem::path(dir_) / next_name()).string();
}

void ShardSetWriter::write(const std::vector<Sample>& samples, const ShardInfo& info,
                           nlohmann::json entry) {
  write_shard(next_path(), samples, info);
  record(static_cast<int64_t>(samples.size()), std::move(entry), false);
}

void ShardSetWriter::keep(int64_t samples, nlohmann::json entry) {
  record(samples, std::move(entry), false);
}

void ShardSetWriter::finish() {
  record(-1, {}, true);
  // Shards of an earlier run in this folder that the finished manifest does not list (a run
  // with more samples, or another --shard-size) would sit beside the set as if they were part
  // of it: removed. Only files named as this writer names shards are touched.
  const auto listed = names();
  const std::regex ours(R"(shard-[0-9]{5,}\.h5)");
  std::error_code ec;
  for (std::filesystem::directory_iterator it(dir_, ec), end; !ec && it != end; it.increment(ec)) {
    const auto name = it->path().filename().string();
    std::error_code st;
    if (!std::regex_match(name, ours) || !it->is_regular_file(st) ||
        std::find(listed.begin(), listed.end(), name) != listed.end())
      continue;
    std::error_code rm;
    std::filesystem::remove(it->path(), rm);
  }
}

std::vector<std::string> ShardSetWriter::names() const {
  std::vector<std::string> out;
  for (const auto& e : shards_) out.push_back(e.at("file").get<std::string>());
  return out;
}

void ShardSetWriter::record(int64_t samples, nlohmann::json entry, bool complete) {
  if (samples >= 0) {
    nlohmann::json e = {{"file", next_name()}, {"samples", samples}};
    for (auto& [key, v] : entry.items()) e[key] = v;
    shards_.push_back(std::move(e));
  }
  const nlohmann::json manifest = {{"schema", kShardSchema}, {"version", kShardVersion},
                                   {"source", source_},      {"complete", complete},
                                   {"options", options_},    {"shards", shards_}};
  fs::write_file_atomic((std::filesystem::path(dir_) / "manifest.json").string(),
                        manifest.dump(2) + "\n");
}

}  // namespace hgf::data
