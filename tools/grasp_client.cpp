// A C++ client of `hograspflow serve`: posts one frame to POST /v1/infer and prints the best
// grasps of each hand in the camera frame. Deliberately small and free of the project's
// libraries (cpp-httplib and nlohmann-json only), as a robot program would embed it.
//
//   build/tools/grasp_client --url 127.0.0.1:8080 --rgb rgb.png --depth depth.png
//       --intrinsics K.json --hands hands.json [--extrinsics E.json] [--options '{"top_k": 5}']
//       [--token TOKEN]
//
// Exit status: 0 on a 200 reply, 1 with the server's message otherwise.
#include <httplib.h>

#include <fstream>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

namespace {

bool read_file(const std::string& path, std::string& out) {
  std::ifstream f(path, std::ios::binary);
  if (!f) return false;
  std::ostringstream s;
  s << f.rdbuf();
  out = s.str();
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  std::map<std::string, std::string> arg;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string k = argv[i];
    if (k.rfind("--", 0) != 0) {
      std::cerr << "error: expected --name value pairs, got '" << k << "'\n";
      return 1;
    }
    arg[k.substr(2)] = argv[i + 1];
  }
  const std::string url = arg.count("url") ? arg["url"] : "127.0.0.1:8080";
  const auto colon = url.rfind(':');
  if (colon == std::string::npos) {
    std::cerr << "error: --url must be host:port, got '" << url << "'\n";
    return 1;
  }
  httplib::Client client(url.substr(0, colon), std::stoi(url.substr(colon + 1)));
  client.set_read_timeout(300, 0);
  httplib::MultipartFormDataItems form;
  for (const char* field : {"rgb", "depth", "intrinsics", "hands", "boxes", "extrinsics"}) {
    if (!arg.count(field)) continue;
    std::string content;
    if (!read_file(arg[field], content)) {
      std::cerr << "error: " << arg[field] << ": cannot read --" << field << "\n";
      return 1;
    }
    form.push_back({field, content, arg[field], "application/octet-stream"});
  }
  if (arg.count("options")) form.push_back({"options", arg["options"], "", "application/json"});
  httplib::Headers headers;
  if (arg.count("token")) headers.emplace("Authorization", "Bearer " + arg["token"]);
  const auto res = client.Post("/v1/infer", headers, form);
  if (!res) {
    std::cerr << "error: " << url << ": " << httplib::to_string(res.error()) << "\n";
    return 1;
  }
  const auto doc = nlohmann::json::parse(res->body, nullptr, false);
  if (res->status != 200 || doc.is_discarded()) {
    std::cerr << "error: HTTP " << res->status << ": "
              << (doc.is_object() && doc.contains("error") ? doc["error"].get<std::string>()
                                                           : res->body)
              << "\n";
    return 1;
  }
  for (size_t k = 0; k < doc["hands"].size(); ++k) {
    const auto& h = doc["hands"][k];
    std::cout << "hand " << k << ": " << h["taxonomy_top"][0]["name"].get<std::string>() << ", "
              << h["kept"] << " grasps kept\n";
    for (size_t i = 0; i < std::min<size_t>(5, h["grasps"].size()); ++i) {
      const auto& g = h["grasps"][i];
      const auto& T = g["T_cam_grasp"];  // 4x4 rows, metres, camera frame (OpenCV)
      std::cout << "  #" << g["rank"] << " score " << g["score"].get<double>() << " position ["
                << T[0][3] << ", " << T[1][3] << ", " << T[2][3] << "] m, width "
                << g["width"].get<double>() * 1000 << " mm\n";
    }
  }
  return 0;
}
