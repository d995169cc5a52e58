// OBJ (tinyobjloader) and PLY meshes -> labels::load_mesh; the first byte picks the extension.
#include "fuzz_util.hpp"
#include "labels/mesh.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  const auto path = hgf::fuzz::temp_file(data + 1, size - 1, data[0] % 2 ? ".ply" : ".obj");
  hgf::fuzz::expect_clean([&] {
    const auto m = hgf::labels::load_mesh(path);
    // A loaded mesh's faces must index its vertices.
    if (m.faces.size() && (m.faces.minCoeff() < 0 || m.faces.maxCoeff() >= m.vertices.rows()))
      std::abort();
  });
  return 0;
}
