# One static library per pipeline folder, `hgf_<folder>`, linked to the folders below it with
# PUBLIC dependencies; `hgf` is all of them (what the CLI, the tests and the benchmarks link).
#
# The layering is enforced by the build: before a folder's library compiles, cmake/layering.cmake
# scans its sources, and an #include of a src/ folder that is not among the library's (transitive)
# dependencies fails the build, naming the file, the include and the folders it may use. The
# dependency lists below are therefore the one statement of the architecture (src/README.md
# draws it).

set(HGF_LAYERING_SCRIPT ${PROJECT_SOURCE_DIR}/cmake/layering.cmake)

# hgf_layer(<folder> SOURCES <files relative to src/<folder>> DEPS <folders below>
#           [PRIVATE_LIBS <third-party targets>])
function(hgf_layer name)
  cmake_parse_arguments(L "" "" "SOURCES;DEPS;PRIVATE_LIBS" ${ARGN})
  set(allowed ${name})
  foreach(d ${L_DEPS})
    get_property(below GLOBAL PROPERTY HGF_LAYER_CLOSURE_${d})
    if(NOT below)
      message(FATAL_ERROR "hgf_layer(${name}): dependency '${d}' is not defined above it")
    endif()
    list(APPEND allowed ${below})
  endforeach()
  list(REMOVE_DUPLICATES allowed)
  set_property(GLOBAL PROPERTY HGF_LAYER_CLOSURE_${name} ${allowed})

  set(srcs)
  foreach(s ${L_SOURCES})
    list(APPEND srcs ${CMAKE_CURRENT_SOURCE_DIR}/${name}/${s})
  endforeach()
  file(GLOB headers CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${name}/*.hpp)
  set(stamp ${CMAKE_CURRENT_BINARY_DIR}/layering/${name}.stamp)
  add_custom_command(
    OUTPUT ${stamp}
    COMMAND ${CMAKE_COMMAND} "-DLAYER=${name}" "-DALLOWED=${allowed}"
            "-DROOT=${CMAKE_CURRENT_SOURCE_DIR}" "-DFILES=${srcs};${headers}" "-DSTAMP=${stamp}"
            -P ${HGF_LAYERING_SCRIPT}
    DEPENDS ${srcs} ${headers} ${HGF_LAYERING_SCRIPT}
    COMMENT "layering: src/${name}"
    VERBATIM)
  add_custom_target(hgf_${name}_layering DEPENDS ${stamp})

  add_library(hgf_${name} STATIC ${srcs})
  add_dependencies(hgf_${name} hgf_${name}_layering)
  set(deps)
  foreach(d ${L_DEPS})
    list(APPEND deps hgf_${d})
  endforeach()
  target_link_libraries(hgf_${name} PUBLIC ${deps} PRIVATE hgf_warnings ${L_PRIVATE_LIBS})
  if(NOT name STREQUAL "core")
    # One precompiled <torch/torch.h> for every target (~24 s per translation unit otherwise).
    target_precompile_headers(hgf_${name} REUSE_FROM hgf_core)
  endif()
endfunction()

hgf_layer(core
  SOURCES runtime.cpp error.cpp fs.cpp npy.cpp progress.cpp safetensors.cpp json_io.cpp limits.cpp
          launch.cpp device.cpp
  PRIVATE_LIBS libzip::zip nlohmann_json::nlohmann_json ${CMAKE_DL_LIBS})
target_include_directories(hgf_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(hgf_core PUBLIC ${TORCH_LIBRARIES} Eigen3::Eigen nlohmann_json::nlohmann_json)
target_compile_definitions(hgf_core PUBLIC HGF_VERSION="${PROJECT_VERSION}")
target_precompile_headers(hgf_core PRIVATE core/pch.hpp)

hgf_layer(geometry SOURCES rotation.cpp so3.cpp se3.cpp r3so3.cpp igso3.cpp pose_io.cpp DEPS core)
# Network-free generative maths: probability paths, ODE/SDE solvers, guidance.
hgf_layer(generative SOURCES paths.cpp solvers.cpp guidance.cpp DEPS geometry)
hgf_layer(labels
  SOURCES mesh.cpp raycast.cpp gripper.cpp antipodal.cpp primitive.cpp
  DEPS core
  PRIVATE_LIBS embree fcl tinyobjloader::tinyobjloader)
hgf_layer(render
  SOURCES raster.cpp camera.cpp image_io.cpp plot.cpp scene_render.cpp gripper_draw.cpp icp.cpp
          depth_noise.cpp
  DEPS labels
  PRIVATE_LIBS stb ZLIB::ZLIB PkgConfig::CAIRO nanoflann::nanoflann)
hgf_layer(hand SOURCES hand_model.cpp procedural.cpp mano.cpp mano_fields.cpp export.cpp
          DEPS geometry render)
hgf_layer(sim SOURCES options.cpp simulator.cpp io.cpp filmstrip.cpp DEPS labels render
          PRIVATE_LIBS mujoco::mujoco)
hgf_layer(data
  SOURCES hograspnet.cpp taxonomy.cpp shard.cpp synth.cpp preview.cpp hograspnet_label.cpp
          hand_noise.cpp rank_parts.cpp objects.cpp
  DEPS hand labels render
  PRIVATE_LIBS ${HDF5_CXX_LIBRARIES} ${HDF5_LIBRARIES})
target_include_directories(hgf_data SYSTEM PRIVATE ${HDF5_INCLUDE_DIRS})
hgf_layer(model SOURCES config.cpp networks.cpp networks_fused.cpp state_dict.cpp grasp_model.cpp dinov2.cpp
          DEPS generative hand PRIVATE_LIBS ZLIB::ZLIB)
# The fused DiT splits a pass's rows over threads with an OpenMP region (networks_fused.cpp's
# header says why): that one file is compiled with OpenMP, so it cannot reuse the shared
# precompiled header (built without it). GCC only: its libgomp is the runtime LibTorch and
# OpenBLAS use (clang's libomp would be a second one). Off, or without OpenMP, the file compiles
# to one thread per pass (the products still thread inside BLAS). With an official LibTorch 2.x,
# which bundles its own libgomp, turn it off if the two runtimes disagree (docs/deployment.md).
option(HGF_FUSED_OPENMP "split the fused DiT's rows over threads with OpenMP (GCC)" ON)
if(HGF_FUSED_OPENMP AND CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  find_package(OpenMP COMPONENTS CXX)
endif()
if(OpenMP_CXX_FOUND)
  get_target_property(hgf_omp_flags OpenMP::OpenMP_CXX INTERFACE_COMPILE_OPTIONS)
  set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/model/networks_fused.cpp
                              PROPERTIES SKIP_PRECOMPILE_HEADERS ON COMPILE_OPTIONS "${hgf_omp_flags}")
  # The runtime only: linking the imported target would add -fopenmp to every file of the layer.
  target_link_libraries(hgf_model PRIVATE ${OpenMP_CXX_LIBRARIES})
endif()
# Model-driven sampling: the trained network's field integrated by the generative solvers.
hgf_layer(sampling SOURCES grasp_sampler.cpp DEPS model generative)
hgf_layer(train SOURCES trainer.cpp features.cpp distributed.cpp precision.cpp DEPS data model render)
target_include_directories(hgf_train SYSTEM PRIVATE ${HGF_GLOO_INCLUDE_DIR})  # c10d's Gloo
if(HGF_NCCL)  # cmake/nccl.cmake: only where distributed.cpp was seen to compile with it
  target_include_directories(hgf_train SYSTEM PRIVATE ${HGF_NCCL_INCLUDE_DIR})
  set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/train/distributed.cpp
                              PROPERTIES COMPILE_DEFINITIONS HGF_WITH_NCCL=1)
endif()
hgf_layer(eval
  SOURCES emd.cpp metrics.cpp baselines.cpp grasp_io.cpp evaluate.cpp ranking.cpp
          geometric_peer.cpp ablate.cpp report.cpp sweep.cpp rank_sweep.cpp noise_curve.cpp compare.cpp
          placement.cpp wrist_study.cpp image_probe.cpp
  DEPS sampling train sim data
  PRIVATE_LIBS ${LEMON_LIBRARIES})
target_include_directories(hgf_eval SYSTEM PRIVATE ${LEMON_INCLUDE_DIRS})
hgf_layer(deploy
  SOURCES inputs.cpp frames.cpp pipeline.cpp outputs.cpp reconstructor.cpp example.cpp
          infer.cpp viewer.cpp
  DEPS eval sampling data)

# The grasp server: deployment behind HTTP. GET /v1/schema serves the infer document's schema,
# compiled in from docs/ (re-generated when the file changes).
hgf_layer(serve SOURCES admission.cpp connections.cpp metrics.cpp request.cpp server.cpp DEPS deploy
          PRIVATE_LIBS PkgConfig::HTTPLIB)
set(hgf_infer_schema_file ${PROJECT_SOURCE_DIR}/docs/schemas/infer.schema.json)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${hgf_infer_schema_file})
file(READ ${hgf_infer_schema_file} HGF_INFER_SCHEMA)
configure_file(serve/schema.cpp.in ${CMAKE_CURRENT_BINARY_DIR}/generated/infer_schema.cpp @ONLY)
target_sources(hgf_serve PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/generated/infer_schema.cpp)

add_library(hgf INTERFACE)
target_link_libraries(hgf INTERFACE hgf_serve)

add_executable(hograspflow cli/main.cpp cli/common.cpp cli/cmd_data.cpp cli/cmd_model.cpp cli/cmd_eval.cpp
                           cli/cmd_deploy.cpp cli/cmd_sim.cpp cli/cmd_serve.cpp)
target_link_libraries(hograspflow PRIVATE hgf hgf_warnings CLI11::CLI11 nlohmann_json::nlohmann_json)
target_precompile_headers(hograspflow REUSE_FROM hgf_core)
# The bundled model and example frame (hograspflow infer without arguments) live in the source tree;
# the viewer inlines the pinned three.js that scripts/setup installs with npm.
set(HGF_THREE_DIR ${CMAKE_BINARY_DIR}/third_party/node_modules/three CACHE PATH
    "the npm package three (viewer.html), installed by scripts/setup")
target_compile_definitions(hograspflow PRIVATE HGF_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                                               HGF_THREE_DIR="${HGF_THREE_DIR}")
