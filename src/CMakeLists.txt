# The library `hgf`: one target holding every pipeline stage, in the order of src/README.md.
add_library(hgf
  core/runtime.cpp
  core/error.cpp
  core/fs.cpp
  core/npy.cpp
  core/progress.cpp
  core/safetensors.cpp
  geometry/rotation.cpp
  geometry/so3.cpp
  geometry/se3.cpp
  geometry/r3so3.cpp
  geometry/igso3.cpp
  hand/hand_model.cpp
  hand/procedural.cpp
  hand/mano.cpp
  hand/mano_fields.cpp
  render/raster.cpp
  render/camera.cpp
  render/image_io.cpp
  render/plot.cpp
  hand/export.cpp
  labels/mesh.cpp
  labels/raycast.cpp
  labels/gripper.cpp
  labels/antipodal.cpp
  labels/primitive.cpp
  sim/options.cpp
  sim/simulator.cpp
  sim/io.cpp
  sim/filmstrip.cpp
  data/hograspnet.cpp
  data/taxonomy.cpp
  data/shard.cpp
  data/scene_render.cpp
  data/synth.cpp
  data/preview.cpp
  data/hograspnet_label.cpp
  model/config.cpp
  model/networks.cpp
  generative/paths.cpp
  model/grasp_model.cpp
  model/dinov2.cpp
  generative/samplers.cpp
  generative/guidance.cpp
  generative/grasp_sampler.cpp
  train/trainer.cpp
  train/features.cpp
  eval/emd.cpp
  eval/metrics.cpp
  eval/baselines.cpp
  eval/grasp_io.cpp
  eval/evaluate.cpp
  eval/ranking.cpp
  eval/geometric_peer.cpp
  eval/ablate.cpp
  deploy/icp.cpp
  deploy/inputs.cpp
  deploy/frames.cpp
  deploy/pipeline.cpp
  deploy/outputs.cpp
  deploy/reconstructor.cpp
  deploy/example.cpp
)
target_include_directories(hgf PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(hgf PUBLIC ${TORCH_LIBRARIES} Eigen3::Eigen
                          PRIVATE hgf_warnings mujoco::mujoco nanoflann::nanoflann libzip::zip stb embree fcl tinyobjloader::tinyobjloader nlohmann_json::nlohmann_json ZLIB::ZLIB PkgConfig::CAIRO
                          ${HDF5_CXX_LIBRARIES} ${HDF5_LIBRARIES} ${LEMON_LIBRARIES} ${CMAKE_DL_LIBS})
target_include_directories(hgf SYSTEM PRIVATE ${HDF5_INCLUDE_DIRS} ${LEMON_INCLUDE_DIRS})
target_compile_definitions(hgf PUBLIC HGF_VERSION="${PROJECT_VERSION}")
# One precompiled header for torch, reused by every target that links hgf (tests, bench, CLI),
# so <torch/torch.h> is parsed once per build instead of once per translation unit.
target_precompile_headers(hgf PRIVATE core/pch.hpp)

add_executable(hograspflow cli/main.cpp cli/common.cpp cli/cmd_data.cpp cli/cmd_model.cpp cli/cmd_eval.cpp
                           cli/cmd_deploy.cpp cli/cmd_sim.cpp)
target_link_libraries(hograspflow PRIVATE hgf hgf_warnings CLI11::CLI11 nlohmann_json::nlohmann_json)
target_precompile_headers(hograspflow REUSE_FROM hgf)
# The bundled model and example frame (hograspflow infer without arguments) live in the source tree.
target_compile_definitions(hograspflow PRIVATE HGF_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
