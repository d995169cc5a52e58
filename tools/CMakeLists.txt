# The C++ example client of the grasp server: cpp-httplib and nlohmann-json only (no LibTorch),
# as a robot program would embed it.
add_executable(grasp_client grasp_client.cpp)
target_link_libraries(grasp_client PRIVATE PkgConfig::HTTPLIB nlohmann_json::nlohmann_json
                                           hgf_warnings)
